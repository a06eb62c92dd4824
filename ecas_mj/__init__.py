"""ecas_mj: an active collision-avoidance system for e-scooters among pedestrians, in MuJoCo."""

__version__ = "0.1.0"
