"""Commands -> the scooter's actuators: the motor controller's speed loop and the rider's balance.

``LowLevelController.apply(world, command)`` runs every physics step (2 ms) with the ``Command``
held between the tracker's 20 Hz updates. It is plain-float Python (no arrays, no allocation): the
state is read as Python floats in two calls, and MjData's arrays, the element ids and the timestep
are looked up once per world (``_bind``; a controller follows a new world, or ``reset()``).

Speed (the hub-motor controller): a speed reference ``v_ref`` integrates the acceleration demand
(or moves toward ``command.speed`` at ``|command.accel|``); the wheel force is
``m * (a_demand + k_v * (v_ref - v)) + resistance``. Positive force goes to the rear hub motor
(torque-limited, power-limited, and faded to zero in a narrow band around 20 km/h: the speed cap
of the scooter's firmware); negative force goes to the brakes, split front/rear.

Balance (the rider), above walking pace: steer into the lean. The curvature demand
``kappa = tan(command.steer) / wheelbase`` sets a desired roll ``phi_d = atan(v_a^2 kappa / g)``;
the handlebar angle is the kinematic ``atan(L kappa)`` plus a roll feedback from the inverted
pendulum ``h phi'' = g phi - (v^2 / L) delta`` placed at ``omega_n`` and ``zeta``:
``delta = atan(L kappa) + w (L / v^2) [(g + h omega_n^2)(phi - phi_r) + 2 zeta omega_n h (phi' - phi_r')]``
(gains scheduled with 1/v^2, v floored at ``v_schedule_min``); rate- and angle-limited. ``v_a`` is
the speed; while braking it is the speed ``brake_anticipation`` ahead, so the rider stands the
scooter up while it is still fast enough to be steered upright. ``phi_r = phi_d + e``: the
hand-over offset ``e`` is zero in a ride and starts from the roll and roll rate at lift-off (below).
Standing up from a lean takes time (the handlebar saturates), so while the lean exceeds
``brake_free_lean`` the braking is limited to what keeps the speed above ``v_stand_up`` until the
lean is gone at ``stand_up_rate`` (a rider does not brake hard in a deep lean; a tracker sees a
lower deceleration than it asked for until the scooter is nearly upright).

Below walking pace the rider puts a foot down, on the side the scooter leans to (either foot).
The legs work on ``roll_e = phi - atan(v r / g)``, the lean beyond the turn being ridden (``r`` the
measured yaw rate): that is the part a foot has to carry.
- slowing below ``v_foot_ready``, the rider takes the feet off the deck and holds them
  ``foot_clearance`` above the ground, and keeps the lean at least ``foot_side_lean`` toward the
  one on the side of the lean, more so nearer ``v_foot_down`` (so the lean cannot drift to the other
  side). Issue #22: with only that foot held ready, a hard stop at walking pace (an emergency brake
  at 1.1-1.7 m/s) tipped the deck the other way; that foot's full travel (0.4 s) let the lean reach
  0.13 rad before it touched, too much for the rear foot to right without lifting the rear tyre. Braking
  so hard that the speed falls to ``v_foot_down`` within ``foot_ready_time``, the feet are held ready at
  once, whatever the speed: the legs take 0.3 s to reach the ready height (their extension's rate and the
  servo's lag), and an emergency brake (3.5 m/s^2) from 1.9 m/s reaches ``v_foot_down`` 0.17 s after
  ``v_foot_ready``;
- below ``v_foot_down`` (or at once, below ``v_foot_up``, when the roll runs away from its
  reference by ``rescue_roll``) the foot reaches for the ground: a real contact (normal force only:
  the rider steps along). On touching it the leg catches the deck at its lean and sets it on
  ``stand_lean`` toward the foot (the scooter stands tilted onto the foot, as a rider's does when
  standing with one foot down). A foot only pushes: should the deck tip the other way by
  ``switch_roll`` (beyond the turn's lean while the support foot is on the ground; the whole lean
  once it is off the ground, since the turn holds the lean only while the speed lasts), the other
  foot goes down. While the deck leans toward the other side, that foot is held ready
  ``foot_clearance`` above the ground, so that the change of feet is a short step: on a foot going
  down or standing, below ``v_foot_down`` (no steering balance left), and in the push-off once the
  deck leans more than ``switch_roll`` the other way (not at every small lean of a push-off: a leg
  swung out then disturbs the hand-over to the roll loop, and a start from rest strays 0.34 m off its
  line instead of 0.12 m). Issue #22: held ready only once the support foot felt no load and the lean
  passed ``stand_lean``, the other foot was 0.25 m off the ground when an emergency brake came in a
  push-off at 1.25 m/s with the deck 0.03 rad over; it landed at 0.13 rad, its leg's push lifted the
  front tyre and the scooter fell over the foot and the rear tyre at rest. Issue #7: at crawl speed in a tight turn the support
  foot hung unloaded on the outside of the turn, the deck leaning into it; as the speed fell the
  turn stopped holding the lean, and the inner foot, reached for from the deck only then (a leg's
  travel and the servo's lag, 0.4 s), touched down at 7-12 deg and 15-25 deg/s. The rear (right)
  foot, 0.17 m behind the centre of mass, then carries more than the 630 N that unloads the rear
  tyre (858 N x 0.48 m / 0.65 m): the scooter pivoted over the line from the foot to the front tyre
  and fell;
- on the foot the handlebar follows the kinematic demand; from ``v_balance`` up the roll feedback
  fades in, with the lean the leg holds as its reference, but only while the foot carries no
  weight (on the ground the foot holds the lean, and steering would only turn the scooter);
- starting again (above ``v_lift`` while accelerating, or above ``v_foot_up``) the leg pushes off:
  it sets the deck upright (to ``lift_lean``) on two first-order lags no faster than the inverted
  pendulum, so the deck does not run ahead of it; above ``v_foot_up`` the foot lifts and the roll
  loop takes over without a step: the hand-over offset ``e`` starts from the reference it had on
  the foot (or, if the foot never found the ground, from the roll and roll rate of that moment) and
  decays to zero (critically damped at ``handover_omega``); the feedback's share rises at
  ``1 / handover_ramp`` per second. Pushing off above ``v_foot_down``, a deck that tips away from
  the foot (``switch_roll``, as above) is the steering's to catch: the foot lifts and the roll loop
  takes over at once, rather than the other foot going down. Issue #22: that foot, the rear one
  for a tip to the right, landed at 1.3-1.5 m/s with the deck already 0.1-0.15 rad over, carried
  700-800 N (nearly the whole weight) and lifted the rear tyre; the scooter pivoted on the
  frictionless foot and the front tyre (yaw rate 1.5 rad/s), lost its speed and fell onto the foot.
The rider stands upright on the deck (the ``rider_lean`` servo holds zero), except on a planted foot with
the deck leaning onto it beyond ``upright_roll`` (and the turn's lean): the body then leans back the other
way by the excess, up to ``upright_lean_max``, as a rider standing on one foot keeps the body over it.
Issue #22: the right foot is the rear one, 0.17 m behind the centre of mass, so that the line from it to
the front tyre passes 0.2 m beside the wheels' line where the centre of mass is; in a hard stop in a
right turn (students003 at 24.7 s, the oracle: an emergency brake at 1.9 m/s, the handlebar at -0.4 rad)
the foot landed at 0.11 rad and 0.33 rad/s, righting the deck took it 600-800 N, the rear tyre lifted
(0 N), and the scooter, on the foot and the front tyre alone, tipped over the line between them at rest
(0.17 rad nearly static, then fallen in 1 s). Leaning the body back (0.04 rad) moves the centre of mass
back inside that line; the rear tyre comes down again and the deck is set on ``stand_lean``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ecas_mj.sim import constants as C
from ecas_mj.types import SPEED_LIMIT, Command

G = 9.81  # m/s^2

# phases of the rider's balance
RIDE = 0  # both feet on the deck (one may be held ready above the ground): the roll loop balances
DOWN = 1  # a support foot on (or going to) the ground
LIFT = 2  # pushing off the foot: the leg sets the deck upright before the foot lifts


@dataclass(frozen=True)
class LowLevelConfig:
    """Gains and limits of the motor controller and the rider model (SI units)."""

    # vehicle (scooter.xml)
    mass: float = C.TOTAL_MASS  # kg, scooter + rider
    wheelbase: float = C.WHEELBASE  # m
    wheel_radius: float = C.WHEEL_RADIUS  # m
    com_height: float = 0.99  # m, centre of mass of scooter + rider above the ground
    # motor controller
    v_max: float = SPEED_LIMIT  # m/s, firmware speed cap (German eKFV: 20 km/h)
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
    brake_anticipation: float = 0.4  # s, while braking the desired lean is that of the speed this far ahead
    brake_free_lean: float = 0.08  # rad, braking is not limited below this lean
    v_stand_up: float = 2.5  # m/s, a deeper lean must be gone before the speed falls to this
    stand_up_rate: float = 0.2  # rad/s, how fast the rider steers out of a lean while braking (conservative)
    lean_brake_min: float = 0.5  # m/s^2, braking allowed in any lean
    # foot down (below walking pace)
    v_foot_down: float = 1.0  # m/s, put the foot down below this speed
    v_foot_up: float = 1.6  # m/s, lift it above this speed
    v_foot_ready: float = 1.6  # m/s, slowing below this, hold both feet just above the ground
    foot_ready_time: float = 0.3  # s, or sooner, braking so hard that the speed falls to v_foot_down within this
    v_lift: float = 0.3  # m/s, accelerating above this, the leg pushes the deck upright for the lift
    v_balance: float = 0.8  # m/s, on the foot, the roll feedback fades in from this speed to v_foot_up
    v_lift_latest: float = 2.0  # m/s, the foot lifts at this speed even if the deck is not yet upright
    slowing_accel: float = -0.2  # m/s^2, an acceleration demand below this counts as slowing down
    foot_clearance: float = 0.04  # m, height of a held-ready foot above the ground (slowing down; on a foot,
    #   the other one while the deck leans to its side)
    foot_side_lean: float = 0.02  # rad, least lean toward the held-ready foot
    side_lean_rate: float = 0.2  # rad/s, how fast that least lean is brought in
    side_preview: float = 0.2  # s, the lean side is that of roll + side_preview * roll rate
    rescue_roll: float = 0.12  # rad, below v_foot_up a roll error this large and growing puts the foot down at once
    stand_lean: float = 0.04  # rad, the deck's lean onto the support foot when standing
    lift_lean: float = 0.0  # rad, the deck lean toward the foot at lift-off (the extended leg's own mass
    #   then still puts the centre of mass about 0.01 rad toward the foot, which its retraction removes)
    catch_roll_max: float = 0.25  # rad, the largest lean the leg catches the deck at
    turn_lean_tau: float = 0.1  # s, filter of the turn's lean atan(v r / g) the legs add to theirs
    switch_roll: float = 0.015  # rad, on a foot, a lean this far to the other side and growing puts the other foot down
    #   (beyond the turn's lean while the support foot is on the ground, the whole lean once it is off it)
    upright_roll: float = 0.06  # rad, on a planted foot, the deck leaning onto it beyond this (and the turn's lean) ...
    upright_lean_max: float = 0.04  # rad ... the rider leans the body back by the excess on the deck, up to this
    stand_tau: float = 0.35  # s, time constant of the leg's moves of the deck's lean; a foot only pushes, so
    #   this is no faster than the inverted pendulum's own sqrt(h / g) = 0.32 s (the deck never runs ahead)
    stand_tau_start: float = 0.1  # s, a first lag before it, so that each move starts at zero rate
    stand_tol: float = 0.003  # rad, the foot lifts once the deck is this close to lift_lean
    foot_preload: float = 0.0  # m, support-leg extension past ground contact
    foot_reach: float = 0.01  # m, how far past the ground a foot going down reaches for it
    foot_touch: float = 0.001  # m, a foot this close to the ground has touched it
    lean_rate_max: float = 0.5  # rad/s, how fast the rider shifts the lean
    foot_rate_max: float = 1.0  # m/s, how fast the support leg extends or retracts (0.25 m in 0.25 s)
    handover_omega: float = 8.0  # rad/s, decay of the roll reference from the lift-off roll to phi_d
    handover_ramp: float = 0.15  # s, time for the roll feedback's share to go from 0 to 1 (or back)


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
        self.foot_cmd = 0.0  # m, right support leg
        self.foot_cmd_left = 0.0  # m, left support leg
        self.phase = RIDE
        self.side = 0  # support (or held-ready) foot: -1 right, +1 left, 0 none
        self.ready = False  # in RIDE: a foot is held just above the ground
        self.side_lean = 0.0  # rad, the least lean toward the ready foot now (rate-limited)
        self.stand_roll = 0.0  # rad, the deck roll the support leg holds now
        self.stand_to = 0.0  # rad, where the leg moves it
        self.stand_mid = 0.0  # rad, state of the first lag of that move
        self.stand_rate = 0.0  # rad/s, rate of stand_roll
        self.turn_lean = 0.0  # rad, atan(lateral acceleration / g) of the turn being ridden (filtered)
        self.planted = False  # the support foot has touched the ground since it went down
        self.handover = 0.0  # rad, offset of the roll reference from phi_d (hand-over from the foot)
        self.handover_rate = 0.0  # rad/s
        self.feedback_weight = 1.0  # 0..1, share of the roll feedback in the handlebar angle
        self.last_motor_torque = 0.0  # N m, for logs
        self.last_brake_torque = 0.0  # N m, total demanded

    @property
    def foot_down(self) -> bool:
        """True while a support foot is on (or going to) the ground."""
        return self.phase != RIDE

    def _bind(self, world) -> None:
        d = world.data
        self._world = world
        # looked up once: MjData's arrays (views that stay valid), element ids, the timestep
        self._qpos, self._qvel, self._ctrl, self._geom_xpos = d.qpos, d.qvel, d.ctrl, d.geom_xpos
        self._dt = float(world.model.opt.timestep)
        self._q, self._v0 = world.qadr_root, world.vadr_root
        self._v_rear, self._v_front, self._q_lean = world.v_rear, world.v_front, world.q_lean
        self._acts = (world.act_motor, world.act_front_brake, world.act_rear_brake, world.act_steer,
                      world.act_lean, world.act_foot, world.act_foot_left)
        self._feet = (world.geom_support_foot, world.geom_support_foot_left)  # right, left
        self.v_ref = max(0.0, world.ego_state().speed)
        self.steer_cmd = float(d.qpos[world.q_steer])
        self.lean_cmd = float(d.qpos[world.q_lean])
        self.foot_cmd = float(d.qpos[world.q_foot])
        self.foot_cmd_left = float(d.qpos[world.q_foot_left])
        self.phase, self.side, self.ready = RIDE, 0, False
        self.feedback_weight = 1.0
        if self.foot_cmd > 0.5 * world.foot_ground_extension(self.lean_cmd, 0.0, -1):
            self.phase, self.side = DOWN, -1
        elif self.foot_cmd_left > 0.5 * world.foot_ground_extension(self.lean_cmd, 0.0, 1):
            self.phase, self.side = DOWN, 1
        if self.phase == DOWN:
            self.feedback_weight = 0.0
            self._start_stand(world.ego_state().roll, self.side * self.config.stand_lean)
        self.planted = self.phase == DOWN
        self.turn_lean = 0.0
        self.handover = self.handover_rate = 0.0
        self.side_lean = 0.0

    def _lean_side(self, roll: float, roll_rate: float, kappa: float) -> int:
        """The side the scooter leans to (+1 left, -1 right): by the previewed roll, else the turn, else right."""
        pred = roll + self.config.side_preview * roll_rate
        if abs(pred) > 0.005:
            return 1 if pred > 0 else -1
        if kappa != 0.0:
            return 1 if kappa > 0 else -1
        return -1

    def apply(self, world, command: Command) -> None:
        """Set ``world.data.ctrl`` for this physics step from the held ``command``."""
        if world is not self._world:
            self._bind(world)
        cfg = self.config
        qpos, qvel, ctrl = self._qpos, self._qvel, self._ctrl
        act_motor, act_front_brake, act_rear_brake, act_steer, act_lean, act_foot, act_foot_left = self._acts
        dt = self._dt
        # --- state (plain floats) ---------------------------------------------------------------
        q, v0 = self._q, self._v0
        qv = qvel.tolist()  # every joint velocity as Python floats (one call)
        w, qx, qy, qz = qpos[q + 3 : q + 7].tolist()
        vx, vy, _, wx, wy, wz = qv[v0 : v0 + 6]  # world linear, body angular velocity
        yaw = math.atan2(2 * (qx * qy + w * qz), 1 - 2 * (qy * qy + qz * qz))
        roll = -math.atan2(2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy))
        roll_rate = -wx  # body-x angular velocity, positive = leaning further left
        v = vx * math.cos(yaw) + vy * math.sin(yaw)
        yaw_rate = (2 * (qx * qz - w * qy) * wx + 2 * (qy * qz + w * qx) * wy
                    + (1 - 2 * (qx * qx + qy * qy)) * wz)  # world z of the body angular velocity
        # the lean that balances the turn being ridden (the rider feels the lateral acceleration)
        turn_lean = math.atan(v * yaw_rate / G)
        self.turn_lean += (turn_lean - self.turn_lean) * dt / cfg.turn_lean_tau
        roll_e = roll - self.turn_lean  # the lean the support foot has to carry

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
        a_demand = a_d
        a_lim = cfg.max_decel
        excess = abs(roll) - cfg.brake_free_lean
        if excess > 0.0 and self.phase == RIDE:
            a_lim = min(a_lim, max((v - cfg.v_stand_up) * cfg.stand_up_rate / excess, cfg.lean_brake_min))
        if a_d < -a_lim:
            self.v_ref -= (a_d + a_lim) * dt  # undo the part of this step's integration beyond the limit
            a_d = -a_lim
        lo, hi = v - cfg.ref_lead_max, v + cfg.ref_lead_max
        self.v_ref = min(max(self.v_ref, lo, 0.0), hi, cfg.v_max)
        force = cfg.mass * (a_d + cfg.speed_kp * (self.v_ref - v))
        if v > 0.05:
            force += cfg.rolling_resistance + 0.6125 * cfg.drag_area * v * v
        omega_rear = qv[self._v_rear]
        omega_front = qv[self._v_front]
        if force > 0.0 and not (self.v_ref <= 0.0 and a_d <= 0.0):
            torque = force * cfg.wheel_radius
            torque = min(torque, cfg.motor_torque_max)
            if omega_rear > 1.0:
                torque = min(torque, cfg.motor_power_max / omega_rear)
            fade = (cfg.v_max + 0.5 * cfg.governor_band - v) / cfg.governor_band
            torque *= min(max(fade, 0.0), 1.0)
            ctrl[act_motor] = torque
            ctrl[act_front_brake] = 0.0
            ctrl[act_rear_brake] = 0.0
            self.last_motor_torque, self.last_brake_torque = torque, 0.0
        else:
            ctrl[act_motor] = 0.0
            brake = -force * cfg.wheel_radius
            if self.v_ref <= 0.0 and a_d <= 0.0 and v < 0.3:
                brake = cfg.brake_front_torque_max + cfg.brake_rear_torque_max  # hold at standstill
            front = min(brake * cfg.brake_front_share, cfg.brake_front_torque_max)
            rear = min(brake - front, cfg.brake_rear_torque_max)
            # damper brakes: torque = kv * ctrl * |omega| until the torque limit
            ctrl[act_front_brake] = min(front / (cfg.brake_kv * max(abs(omega_front), 1e-3)), 1.0)
            ctrl[act_rear_brake] = min(rear / (cfg.brake_kv * max(abs(omega_rear), 1e-3)), 1.0)
            self.last_motor_torque, self.last_brake_torque = 0.0, front + rear

        # --- the roll loop's reference ----------------------------------------------------------
        L = cfg.wheelbase
        kappa = math.tan(command.steer) / L
        delta = math.atan(L * kappa)
        # braking: the lean of the speed brake_anticipation ahead, at the demanded deceleration
        v_a = max(v + min(a_demand, 0.0) * cfg.brake_anticipation, 0.0)
        phi_d = math.atan(v_a * v_a * kappa / G)
        phi_d = min(max(phi_d, -cfg.roll_max), cfg.roll_max)
        # the least lean toward a held-ready foot: it grows as the speed falls to v_foot_down, and is
        # brought in and out at a limited rate
        side_lean = 0.0
        if self.phase == RIDE and self.ready:
            closeness = (cfg.v_foot_ready - v) / (cfg.v_foot_ready - cfg.v_foot_down)
            side_lean = cfg.foot_side_lean * min(max(closeness, 0.0), 1.0)
        smax = cfg.side_lean_rate * dt
        if side_lean != self.side_lean:
            self.side_lean += min(max(side_lean - self.side_lean, -smax), smax)
        if self.side != 0 and self.side_lean > 0.0:
            phi_d = self.side * max(self.side * phi_d, self.side_lean)

        # --- feet: which phase (the legs work on roll_e, the lean beyond the turn's) ---------------
        slowing = a_d < cfg.slowing_accel
        phase = self.phase
        if phase == RIDE:
            err = roll - phi_d - self.handover
            runaway = v < cfg.v_foot_up and abs(err) > cfg.rescue_roll and err * roll_rate > 0.0
            if v < cfg.v_foot_down or runaway:
                if runaway:
                    side = 1 if roll > 0 else -1
                elif self.ready:
                    side = self.side
                else:
                    side = self._lean_side(roll, roll_rate, kappa)
                # the foot reaches for the ground; the leg catches the deck at its lean on touching it
                self.phase, self.side, self.ready, self.planted = DOWN, side, False, False
            elif slowing and (v < cfg.v_foot_ready or v - cfg.v_foot_down < -a_d * cfg.foot_ready_time):
                lean_side = self._lean_side(roll, roll_rate, kappa)
                if not self.ready:
                    self.ready, self.side = True, lean_side
                elif lean_side != self.side and abs(roll) > 2.0 * cfg.foot_side_lean:
                    self.side = lean_side  # the lean went over: hold the other foot ready
            elif self.ready and (a_d >= 0.0 or v > cfg.v_foot_up):
                self.ready = False  # not slowing down any more: the foot back on the deck
        elif phase == LIFT and v > cfg.v_foot_down and self._tipping_away(roll, roll_e, roll_rate):
            # pushing off at riding pace, the deck tipping away from the foot: the steering catches it (the
            # roll loop takes over from the foot's reference), not the other foot (module docstring)
            self._lift_off(phi_d)
        elif v < cfg.v_foot_up and self._tipping_away(roll, roll_e, roll_rate):
            # the deck tips away from the support foot (a foot only pushes): put the other one down
            self.phase, self.side, self.planted = DOWN, -self.side, False
        elif phase == DOWN:
            if self.planted and (v > cfg.v_foot_up or (v > cfg.v_lift and a_d > 0.0)):
                # push off: the leg sets the deck upright (its load goes), then the foot lifts
                self.phase = LIFT
                self._start_stand(self.stand_roll, self.side * cfg.lift_lean)
            elif v > cfg.v_foot_up:
                # fast again before the foot found the ground: the roll loop takes over from now
                self.phase, self.ready = RIDE, False
                self.handover, self.handover_rate = roll - phi_d, roll_rate
        elif phase == LIFT:
            if v < cfg.v_lift or slowing:
                self.phase = DOWN
                self._start_stand(self.stand_roll, self.side * cfg.stand_lean)
            elif v > cfg.v_foot_up and (abs(self.stand_roll - self.stand_to) < cfg.stand_tol or v > cfg.v_lift_latest):
                self._lift_off(phi_d)

        # --- support leg: the lean it holds ----------------------------------------------------------
        foot_ext = 0.0
        if self.phase != RIDE and not self.planted:
            # reaching for the ground at the present lean; the leg takes the deck once the foot is on it
            foot_ext = world.foot_ground_extension(self.lean_cmd, roll, self.side) + cfg.foot_reach
            foot = self._feet[1] if self.side > 0 else self._feet[0]
            if self._geom_xpos[foot, 2] < C.FOOT_RADIUS + cfg.foot_touch:
                self.planted = True
                s = self.side
                self._start_stand(s * min(max(s * roll_e, 0.0), cfg.catch_roll_max), s * cfg.stand_lean)
        elif self.phase != RIDE:
            # the lean it holds beyond the turn's: two first-order lags toward stand_to
            self.stand_mid += (self.stand_to - self.stand_mid) * dt / cfg.stand_tau_start
            self.stand_rate = (self.stand_mid - self.stand_roll) / cfg.stand_tau
            self.stand_roll += self.stand_rate * dt
            foot_ext = world.foot_ground_extension(self.lean_cmd, self.stand_roll + self.turn_lean, self.side)
            foot_ext += cfg.foot_preload
        elif self.ready:
            foot_ext = self._held_ready(world, qpos[self._q_lean].item(), roll, self.side)
        # while the deck leans toward the other side, the other foot is held ready just above the
        # ground (a change of feet is then a short step, not the leg's travel): going down or standing,
        # below v_foot_down, or pushing off with the deck leaning beyond switch_roll toward the other side
        other_ext = 0.0
        if self.phase != RIDE and self.side * (roll + cfg.side_preview * roll_rate) < 0.0 and (
                self.phase == DOWN or v < cfg.v_foot_down or self.side * roll < -cfg.switch_roll):
            other_ext = self._held_ready(world, self.lean_cmd, roll, -self.side)
        elif self.ready:  # slowing down: both feet held ready (the lean may go either way in a stop)
            other_ext = self._held_ready(world, qpos[self._q_lean].item(), roll, -self.side)

        # --- handlebar: kinematic demand + roll feedback ------------------------------------------
        if self.handover != 0.0 or self.handover_rate != 0.0:
            wn_h = cfg.handover_omega
            self.handover_rate += (-2.0 * wn_h * self.handover_rate - wn_h * wn_h * self.handover) * dt
            self.handover += self.handover_rate * dt
            if abs(self.handover) < 1e-7 and abs(self.handover_rate) < 1e-6:
                self.handover = self.handover_rate = 0.0  # decayed: the plain roll loop again
        if self.phase == RIDE:
            w_target = 1.0
            phi_r, phi_r_rate = phi_d + self.handover, self.handover_rate
        else:
            # on (or reaching for) the foot the rider steers along the lean the leg holds (toward the
            # foot), the more the faster, but only while the foot carries no weight (on the ground
            # the foot holds the lean; steering would only turn the scooter)
            w_target = min(max((v - cfg.v_balance) / (cfg.v_foot_up - cfg.v_balance), 0.0), 1.0)
            foot = self._feet[1] if self.side > 0 else self._feet[0]
            if self._geom_xpos[foot, 2] < C.FOOT_RADIUS + cfg.foot_touch:
                w_target = 0.0
            if self.planted:
                phi_r, phi_r_rate = self.turn_lean + self.stand_roll, self.stand_rate
            else:
                phi_r, phi_r_rate = self.turn_lean + self.side * cfg.stand_lean, 0.0
        ramp = dt / cfg.handover_ramp
        if w_target != self.feedback_weight:
            self.feedback_weight += min(max(w_target - self.feedback_weight, -ramp), ramp)
        if self.feedback_weight > 0.0:
            vs = max(v, cfg.v_schedule_min)
            h, wn, zeta = cfg.com_height, cfg.roll_omega, cfg.roll_zeta
            gain = L / (vs * vs)
            fb = gain * ((G + h * wn * wn) * (roll - phi_r) + 2.0 * zeta * wn * h * (roll_rate - phi_r_rate))
            delta += self.feedback_weight * fb
        delta = min(max(delta, -cfg.steer_max), cfg.steer_max)
        dmax = cfg.steer_rate_max * dt
        self.steer_cmd += min(max(delta - self.steer_cmd, -dmax), dmax)
        ctrl[act_steer] = self.steer_cmd

        # --- rider (upright on the deck, or leaning off a deck tipped onto the foot) and support legs --
        lmax = cfg.lean_rate_max * dt
        lean_to = 0.0
        if self.phase != RIDE and self.planted:
            excess = self.side * roll_e - cfg.upright_roll
            if excess > 0.0:  # the deck tips onto the foot beyond upright_roll: the body leans the other way
                lean_to = -self.side * min(excess, cfg.upright_lean_max)
        if self.lean_cmd != lean_to:
            self.lean_cmd += min(max(lean_to - self.lean_cmd, -lmax), lmax)
        ctrl[act_lean] = self.lean_cmd
        right, left = (other_ext, foot_ext) if self.side > 0 else (foot_ext, other_ext)
        fmax = cfg.foot_rate_max * dt
        if right != self.foot_cmd:
            self.foot_cmd += min(max(right - self.foot_cmd, -fmax), fmax)
        if left != self.foot_cmd_left:
            self.foot_cmd_left += min(max(left - self.foot_cmd_left, -fmax), fmax)
        ctrl[act_foot] = self.foot_cmd
        ctrl[act_foot_left] = self.foot_cmd_left

    def _tipping_away(self, roll: float, roll_e: float, roll_rate: float) -> bool:
        """True if the deck leans to the other side of the support foot and, beyond the turn's lean,
        away from it by switch_roll, and keeps going. With the support foot off the ground the whole
        lean counts (the turn holds it only while the speed lasts, and nothing else does)."""
        s = self.side
        foot = self._feet[1] if s > 0 else self._feet[0]
        lean = roll_e if self._geom_xpos[foot, 2] < C.FOOT_RADIUS + self.config.foot_touch else roll
        return s * roll < 0.0 and s * lean < -self.config.switch_roll and s * roll_rate < 0.0

    def _held_ready(self, world, lean: float, roll: float, side: float) -> float:
        """The leg extension that holds the foot on ``side`` ``foot_clearance`` above the ground (0: on the deck)."""
        ext = world.foot_ground_extension(lean, roll, side)
        return max(ext - self.config.foot_clearance / -C.FOOT_AXIS[2], 0.0)

    def _lift_off(self, phi_d: float) -> None:
        """The foot lifts: the roll loop goes on from the reference it had on the foot (``phi_d`` its own now)."""
        self.phase, self.ready = RIDE, False
        self.handover = self.turn_lean + self.stand_roll - phi_d
        self.handover_rate = self.stand_rate

    def _start_stand(self, roll_from: float, roll_to: float) -> None:
        """Move the deck roll the support leg holds from ``roll_from`` toward ``roll_to`` [rad]."""
        self.stand_roll = self.stand_mid = roll_from
        self.stand_to = roll_to
        self.stand_rate = 0.0
