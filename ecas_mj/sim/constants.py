"""Paths and element names of the MuJoCo models, and the scooter facts the controllers share."""

from __future__ import annotations

from pathlib import Path

ASSETS = Path(__file__).resolve().parents[1] / "assets"
SCOOTER_XML = ASSETS / "scooter" / "scooter.xml"
SCOOTER_SCENE_XML = ASSETS / "scooter" / "scene.xml"

# --- element names in scooter.xml (prefixed with SCOOTER_PREFIX once attached into a world) -----
SCOOTER_PREFIX = "scooter/"
DECK = "deck"
RIDER = "rider"
SUPPORT_LEG = "support_leg"  # the rear (right) shank and foot
SUPPORT_LEG_LEFT = "support_leg_left"  # the front (left) shank and foot
FRONT_WHEEL = "front_wheel"
REAR_WHEEL = "rear_wheel"
STEER_JOINT = "steer"
LEAN_JOINT = "rider_lean"
FOOT_JOINT = "foot_down"
FOOT_LEFT_JOINT = "foot_down_left"
SUPPORT_FOOT_GEOM = "support_foot"
SUPPORT_FOOT_LEFT_GEOM = "support_foot_left"
ACT_MOTOR = "rear_motor"
ACT_FRONT_BRAKE = "front_brake"
ACT_REAR_BRAKE = "rear_brake"
ACT_STEER = "steer"
ACT_LEAN = "rider_lean"
ACT_FOOT = "foot_down"
ACT_FOOT_LEFT = "foot_down_left"

# --- geometry of scooter.xml (kept in step with the XML; tests check them against the model) ---
WHEEL_RADIUS = 0.11  # m, rolling radius of both tyres
WHEELBASE = 0.87  # m, rear to front axle
HEAD_ANGLE = 0.191986  # rad (11 deg), rake of the steering axis from vertical
TOTAL_MASS = 87.5  # kg, scooter 12.5 + rider 75
# support feet: centre at zero extension in the rider frame, extension axis, sphere radius
FOOT_CENTRE_0 = (-0.11, -0.05, 0.045)  # m, rider frame (rider origin on the deck top), right foot
FOOT_AXIS = (0.0, -0.819152, -0.573576)  # unit, rider frame: down and out to the right (55 deg)
FOOT_LEFT_CENTRE_0 = (0.11, 0.05, 0.045)  # m, rider frame, left foot
FOOT_LEFT_AXIS = (0.0, 0.819152, -0.573576)  # unit, rider frame: down and out to the left (55 deg)
FOOT_RADIUS = 0.04  # m
RIDER_HINGE_HEIGHT = 0.16  # m, rider frame origin (deck top) above the ground, upright

# contact bits (contype/conaffinity): who touches whom
BIT_GROUND = 1  # floor and kerbs (the scooter and rider geoms carry their own bits in scooter.xml)
BIT_PEDESTRIAN = 8
