"""Control experiments on the simulated scooter: tracking runs by name, their videos, system identification."""
