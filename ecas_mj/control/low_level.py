"""Commands -> the scooter's actuators: the motor controller's speed loop and the rider's balance.

``LowLevelController.apply(world, command)`` runs every physics step (2 ms) with the ``Command``
held between the tracker's 20 Hz updates. It is plain-float Python (no arrays, no allocation).

Speed (the hub-motor controller): a speed reference ``v_ref`` integrates the acceleration demand
(or moves toward ``command.speed`` at ``|command.accel|``); the wheel force is
``m * (a_demand + k_v * (v_ref - v)) + resistance``. Positive force goes to the rear hub motor
(torque-limited, power-limited, and faded to zero in a narrow band around 20 km/h: the speed cap
of the scooter's firmware); negative force goes to the brakes, split front/rear.

Balance (the rider), above walking pace: steer into the lean. The curvature demand
``kappa = tan(command.steer) / wheelbase`` sets a desired roll ``phi_d = atan(v^2 kappa / g)``;
the handlebar angle is the kinematic ``atan(L kappa)`` plus a roll feedback from the inverted
pendulum ``h phi'' = g phi - (v^2 / L) delta`` placed at ``omega_n`` and ``zeta``:
``delta = atan(L kappa) + (L / v^2) [(g + h omega_n^2)(phi - phi_d) + 2 zeta omega_n h phi']``
(gains scheduled with 1/v^2, v floored at ``v_schedule_min``); rate- and angle-limited.

Below walking pace the rider puts the right foot down: the support leg extends to the ground
(a real contact, normal force only), the rider leans over it, and the handlebar follows the
kinematic curvature demand. Hysteresis: down below ``v_foot_down``, up above ``v_foot_up``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ecas_mj.sim import constants as C
from ecas_mj.types import Command

G = 9.81  # m/s^2


@dataclass(frozen=True)
class LowLevelConfig:
    """Gains and limits of the motor controller and the rider model (SI units)."""

    # vehicle (scooter.xml)
    mass: float = C.TOTAL_MASS  # kg, scooter + rider
    wheelbase: float = C.WHEELBASE  # m
    wheel_radius: float = C.WHEEL_RADIUS  # m
    com_height: float = 0.99  # m, centre of mass of scooter + rider above the ground
    # motor controller
    v_max: float = 20.0 / 3.6  # m/s, firmware speed cap (German eKFV: 20 km/h)
    governor_band: float = 0.2  # m/s, motor torque fades from full at v_max - band/2 to zero at v_max + band/2
    motor_torque_max: float = 16.0  # N m at the rear wheel (hub motor peak)
    motor_power_max: float = 500.0  # W, hub motor peak electrical-limited power
    brake_front_share: float = 0.8  # fraction of the braking torque on the front wheel
    brake_front_torque_max: float = 30.0  # N m (scooter.xml forcerange)
    brake_rear_torque_max: float = 12.0  # N m (scooter.xml forcerange)
    brake_kv: float = 100.0  # N m s/rad, the brakes' damper gain in scooter.xml
    speed_kp: float = 2.0  # 1/s, speed-reference feedback
    ref_lead_max: float = 0.5  # m/s, how far v_ref may run ahead of or behind the measured speed
    default_accel: float = 1.0  # m/s^2, approach rate to a speed target given with accel = 0
    max_decel: float = 4.0  # m/s^2, largest braking demand passed on
    rolling_resistance: float = 9.0  # N, feed-forward for tyre and bearing losses (coast-down, BENCHMARKS.md)
    drag_area: float = 0.63  # m^2, Cd*A feed-forward for air drag, rho = 1.225 kg/m^3 (coast-down)
    # balance (above walking pace)
    roll_omega: float = 6.0  # rad/s, natural frequency of the roll loop (curvature lag ~0.3 s)
    roll_zeta: float = 0.9  # damping ratio of the roll loop
    v_schedule_min: float = 1.3  # m/s, speed floor of the 1/v^2 gain schedule
    roll_max: float = 0.45  # rad, largest desired lean
    steer_max: float = 0.6  # rad, handlebar angle limit (the servo's ctrlrange)
    steer_rate_max: float = 4.0  # rad/s, handlebar rate limit
    # foot down (below walking pace)
    v_foot_down: float = 1.0  # m/s, put the foot down below this speed
    v_foot_up: float = 1.6  # m/s, lift it above this speed
    foot_lean: float = -0.07  # rad, rider lean over the support foot (negative = right)
    foot_preload: float = 0.0  # m, support-leg extension past ground contact
    lean_rate_max: float = 0.5  # rad/s, how fast the rider shifts the lean
    foot_rate_max: float = 1.0  # m/s, how fast the support leg extends or retracts (0.25 m in 0.25 s)


class LowLevelController:
    """Turns a Command into actuator controls of a World, every physics step."""

    def __init__(self, config: LowLevelConfig = LowLevelConfig()):
        self.config = config
        self._world = None
        self.reset()

    def reset(self) -> None:
        """Forget the speed reference, handlebar and foot state (call after World.reset_scooter)."""
        self._world = None
        self.v_ref = 0.0
        self.steer_cmd = 0.0
        self.lean_cmd = 0.0
        self.foot_cmd = 0.0
        self.foot_down = False
        self.last_motor_torque = 0.0  # N m, for logs
        self.last_brake_torque = 0.0  # N m, total demanded

    def _bind(self, world) -> None:
        d = world.data
        self._world = world
        self.v_ref = max(0.0, world.ego_state().speed)
        self.steer_cmd = float(d.qpos[world.q_steer])
        self.lean_cmd = float(d.qpos[world.q_lean])
        self.foot_cmd = float(d.qpos[world.q_foot])
        self.foot_down = self.foot_cmd > 0.5 * world.foot_ground_extension(0.0)

    def apply(self, world, command: Command) -> None:
        """Set ``world.data.ctrl`` for this physics step from the held ``command``."""
        if world is not self._world:
            self._bind(world)
        cfg = self.config
        d = world.data
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        dt = world.model.opt.timestep
        # --- state (plain floats) ---------------------------------------------------------------
        q, v0 = world.qadr_root, world.vadr_root
        w, qx, qy, qz = qpos[q + 3], qpos[q + 4], qpos[q + 5], qpos[q + 6]
        yaw = math.atan2(2 * (qx * qy + w * qz), 1 - 2 * (qy * qy + qz * qz))
        roll = -math.atan2(2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy))
        roll_rate = -qvel[v0 + 3]  # body-x angular velocity, positive = leaning further left
        v = qvel[v0] * math.cos(yaw) + qvel[v0 + 1] * math.sin(yaw)

        # --- speed loop ------------------------------------------------------------------------
        if command.speed is None:
            a_d = command.accel
            self.v_ref += a_d * dt
        else:
            target = min(max(command.speed, 0.0), cfg.v_max)
            rate = abs(command.accel) if command.accel != 0.0 else cfg.default_accel
            gap = target - self.v_ref
            step = rate * dt
            if abs(gap) <= step:
                a_d = 0.0  # at the target: hold it
                self.v_ref = target
            else:
                a_d = rate if gap > 0 else -rate
                self.v_ref += a_d * dt
        a_d = max(a_d, -cfg.max_decel)
        lo, hi = v - cfg.ref_lead_max, v + cfg.ref_lead_max
        self.v_ref = min(max(self.v_ref, lo, 0.0), hi, cfg.v_max)
        force = cfg.mass * (a_d + cfg.speed_kp * (self.v_ref - v))
        if v > 0.05:
            force += cfg.rolling_resistance + 0.6125 * cfg.drag_area * v * v
        omega_rear = qvel[world.v_rear]
        omega_front = qvel[world.v_front]
        if force > 0.0 and not (self.v_ref <= 0.0 and a_d <= 0.0):
            torque = force * cfg.wheel_radius
            torque = min(torque, cfg.motor_torque_max)
            if omega_rear > 1.0:
                torque = min(torque, cfg.motor_power_max / omega_rear)
            fade = (cfg.v_max + 0.5 * cfg.governor_band - v) / cfg.governor_band
            torque *= min(max(fade, 0.0), 1.0)
            ctrl[world.act_motor] = torque
            ctrl[world.act_front_brake] = 0.0
            ctrl[world.act_rear_brake] = 0.0
            self.last_motor_torque, self.last_brake_torque = torque, 0.0
        else:
            ctrl[world.act_motor] = 0.0
            brake = -force * cfg.wheel_radius
            if self.v_ref <= 0.0 and a_d <= 0.0 and v < 0.3:
                brake = cfg.brake_front_torque_max + cfg.brake_rear_torque_max  # hold at standstill
            front = min(brake * cfg.brake_front_share, cfg.brake_front_torque_max)
            rear = min(brake - front, cfg.brake_rear_torque_max)
            # damper brakes: torque = kv * ctrl * |omega| until the torque limit
            ctrl[world.act_front_brake] = min(front / (cfg.brake_kv * max(abs(omega_front), 1e-3)), 1.0)
            ctrl[world.act_rear_brake] = min(rear / (cfg.brake_kv * max(abs(omega_rear), 1e-3)), 1.0)
            self.last_motor_torque, self.last_brake_torque = 0.0, front + rear

        # --- foot: hysteresis on speed --------------------------------------------------------
        if self.foot_down and v > cfg.v_foot_up:
            self.foot_down = False
        elif not self.foot_down and v < cfg.v_foot_down:
            self.foot_down = True

        # --- handlebar -------------------------------------------------------------------------
        L = cfg.wheelbase
        kappa = math.tan(command.steer) / L
        delta = math.atan(L * kappa)
        if self.foot_down:
            lean_target = cfg.foot_lean
        else:
            lean_target = 0.0
            vs = max(v, cfg.v_schedule_min)
            phi_d = math.atan(v * v * kappa / G)
            phi_d = min(max(phi_d, -cfg.roll_max), cfg.roll_max)
            h, wn, zeta = cfg.com_height, cfg.roll_omega, cfg.roll_zeta
            gain = L / (vs * vs)
            delta += gain * ((G + h * wn * wn) * (roll - phi_d) + 2.0 * zeta * wn * h * roll_rate)
        delta = min(max(delta, -cfg.steer_max), cfg.steer_max)
        dmax = cfg.steer_rate_max * dt
        self.steer_cmd += min(max(delta - self.steer_cmd, -dmax), dmax)
        ctrl[world.act_steer] = self.steer_cmd

        # --- rider lean and support leg --------------------------------------------------------
        lmax = cfg.lean_rate_max * dt
        self.lean_cmd += min(max(lean_target - self.lean_cmd, -lmax), lmax)
        ctrl[world.act_lean] = self.lean_cmd
        foot_target = world.foot_ground_extension(self.lean_cmd) + cfg.foot_preload if self.foot_down else 0.0
        fmax = cfg.foot_rate_max * dt
        self.foot_cmd += min(max(foot_target - self.foot_cmd, -fmax), fmax)
        ctrl[world.act_foot] = self.foot_cmd
