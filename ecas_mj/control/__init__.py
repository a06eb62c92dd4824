"""Path-tracking controllers for the MuJoCo scooter: MPC and baselines."""
