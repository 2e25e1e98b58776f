"""The range rule: joint limits whose setpoints stay inside the servo's own range.

The feed-forward sends plan + offset (:mod:`trajgen.feedforward`), and refuses a motion
whose setpoint leaves the servo's range (MuJoCo: the position actuator's ctrlrange / gear;
a Dynamixel servo in Position mode: its Min/Max Position Limit, which the backend sets to
the servo's ``range`` in the robot config, by default the joint's range).  A goal at a joint limit that gravity loads outwards needs a setpoint
beyond the limit, so a limit at the servo's range refuses goals inside the limits.  The
rule: each end of each joint's range is inside the servo's range by the largest offset a
motion inside the limits can need there,

    margin_j(end) = max(0, outward_j(end) + friction_j + inertia_j + coupling_j) / k_j
                  + (b_j / k_j)^2 max_acceleration_j / 2
                  + rounding

    outward_j(end) = max over the other joints' range of the gravity torque at
                     q_j = end pointing out of the range (-g_j at lower, +g_j at upper;
                     negative where gravity holds the joint inwards)

with ``friction_j``, ``inertia_j`` (the largest M_jj x max_acceleration_j) and
``coupling_j`` the torque rule's terms (:mod:`trajgen.torque_rule`, over the whole range:
M_jj does not depend on q_j), ``k_j`` the servo's gain (MuJoCo: sum of gain x gear^2 of
its position actuators; a bus: the config's ``stiffness``, else the MJCF's), ``b_j`` the
velocity share the position loop carries (N m s/rad: the joint damping less the velocity
feed-forward, plus a position actuator's kv x gear^2): near the end the velocity is at
most sqrt(2 a d) at a distance d, and d - (b/k) sqrt(2 a d) is never below
-(b/k)^2 a / 2.  ``rounding`` is half a Goal Position tick on a bus (0 on MuJoCo).  A
setpoint at q = end + d inside moves by at most |dg/dq| d / k < d (a servo stiffer than
the gravity it holds), so the margin at the end bounds the setpoints near it too; the
offset's slew and lag (:mod:`trajgen.feedforward`) average raw offsets, never beyond them.

The rule: ``servo_lower + margin(lower) <= lower`` and ``upper <= servo_upper -
margin(upper)``, on MuJoCo (:meth:`RangeModel.mujoco`) and on a servo chain
(:meth:`RangeModel.dynamixel`: the servo's ``range`` in the robot config, which the
Dynamixel backend writes as its Min/Max Position Limit).  :meth:`RangeBudget.allowed` gives the limits that keep it (rounded
inwards to :data:`DIGITS` decimals); ``trajgen identify`` prints it and never recommends
a limit outside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from trajgen.torque_rule import SAMPLES, SEED, TorqueModel

#: decimals the allowed limits are rounded to (inwards)
DIGITS = 3
#: the allowed limits keep this much more than the margin: the maxima are sampled over
#: the range, which the inset itself changes (a limit recommended at margin x 1 broke
#: the rule by 0.0004 rad once measured at its own new limits)
HEADROOM = 0.05
#: rad: half a Goal Position tick of an X-series servo (4096 per turn), its rounding
HALF_TICK = math.pi / 4096


@dataclass(frozen=True)
class RangeBudget:
    """Each joint's margins (J,) rad at its lower and upper end, the servo's range (J,)
    rad it is measured against and the joint limits (J,) rad; ``range_name`` for
    messages."""

    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    servo_lower: np.ndarray
    servo_upper: np.ndarray
    margin_lower: np.ndarray
    margin_upper: np.ndarray
    range_name: str = "servo range"

    @property
    def ok_lower(self) -> np.ndarray:
        """(J,) bool: the lower ends that keep the rule."""
        return self.lower >= self.servo_lower + self.margin_lower - 1e-9

    @property
    def ok_upper(self) -> np.ndarray:
        """(J,) bool: the upper ends that keep the rule."""
        return self.upper <= self.servo_upper - self.margin_upper + 1e-9

    @property
    def ok(self) -> np.ndarray:
        """(J,) bool: the joints that keep the rule at both ends."""
        return self.ok_lower & self.ok_upper

    def allowed(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) (J,) rad: the limits inset where they break the rule, by the
        margin x (1 + HEADROOM) rounded inwards to DIGITS decimals; kept where they keep
        it."""
        scale, grow = 10.0 ** DIGITS, 1.0 + HEADROOM
        lo = np.where(self.ok_lower, self.lower, np.ceil(
            (self.servo_lower + grow * self.margin_lower) * scale - 1e-6) / scale)
        hi = np.where(self.ok_upper, self.upper, np.floor(
            (self.servo_upper - grow * self.margin_upper) * scale + 1e-6) / scale)
        return lo, hi

    def breaches(self) -> list[str]:
        """One line per joint end that breaks the rule."""
        out = []
        lo, hi = self.allowed()
        for j, n in enumerate(self.joint_names):
            if not self.ok_lower[j]:
                out.append(f"{n} lower {self.lower[j]:g} rad is within {self.margin_lower[j]:.4f} "
                           f"rad (its largest feed-forward offset there) of its {self.range_name} "
                           f"{self.servo_lower[j]:.5g}: at most lower {lo[j]:g}")
            if not self.ok_upper[j]:
                out.append(f"{n} upper {self.upper[j]:g} rad is within {self.margin_upper[j]:.4f} "
                           f"rad (its largest feed-forward offset there) of its {self.range_name} "
                           f"{self.servo_upper[j]:.5g}: at most upper {hi[j]:g}")
        return out


class RangeModel:
    """The gravity at each end of each joint's range (the other joints over theirs) and
    the torque rule's terms, sampled once from the robot's MJCF
    (:class:`~trajgen.arm_model.ArmModel`)."""

    def __init__(self, robot, arm=None, torque: TorqueModel | None = None,
                 samples: int = SAMPLES, seed: int = SEED):
        from trajgen.arm_model import ArmModel
        from trajgen.feedforward import InverseDynamics, MujocoLaw

        self.robot = robot
        arm = ArmModel(robot) if arm is None else arm
        self.torque = TorqueModel(robot, arm) if torque is None else torque
        self.joint_names = tuple(robot.joint_names)
        lower, upper = robot.lower, robot.upper
        J = len(lower)
        rng = np.random.default_rng(seed)
        base = rng.uniform(lower, upper, size=(samples, J))
        base[0] = np.clip(0.0, lower, upper)
        #: (J,) N m: the largest gravity torque pointing out of the range at each end
        self.out_lower = np.empty(J)
        self.out_upper = np.empty(J)
        for j in range(J):
            for end, sign, out in ((lower[j], -1.0, self.out_lower),
                                   (upper[j], 1.0, self.out_upper)):
                q = base.copy()
                q[:, j] = end
                out[j] = (sign * arm.gravity(q)[:, j]).max()
        law = MujocoLaw(arm.model, arm.map)
        ff = InverseDynamics(arm.model, arm.map).ff_gear
        #: MuJoCo's position loop: its gain (J,) N m/rad and velocity share (J,) N m s/rad
        self.mujoco_gain = law.A.copy()
        self.mujoco_velocity = np.abs(self.torque.damping - ff - law.Bv)
        #: the ctrlrange / gear (J,) rad
        self.ctrlrange = (law.lower.copy(), law.upper.copy())

    def budget(self, servo_lower, servo_upper, gain, velocity_share, *,
               rounding: float = 0.0, range_name: str = "servo range") -> RangeBudget:
        """The rule at the robot's limits against a servo range (J,) rad with position
        gain (J,) N m/rad and velocity share (J,) N m s/rad (see the module docstring)."""
        robot = self.robot
        b = self.torque.budget(robot.max_velocity, robot.max_acceleration)
        common = b.friction + b.inertia + b.coupling
        k = np.asarray(gain, dtype=float)
        c = np.asarray(velocity_share, dtype=float) / k
        extra = c * c * robot.max_acceleration / 2.0 + rounding
        margin_lower = np.maximum(0.0, self.out_lower + common) / k + extra
        margin_upper = np.maximum(0.0, self.out_upper + common) / k + extra
        return RangeBudget(self.joint_names, robot.lower.copy(), robot.upper.copy(),
                           np.asarray(servo_lower, float), np.asarray(servo_upper, float),
                           margin_lower, margin_upper, range_name)

    def mujoco(self) -> RangeBudget:
        """The rule on the MuJoCo backend: the ctrlrange, the model's own gain and
        ``_ff`` velocity feed-forward."""
        return self.budget(*self.ctrlrange, self.mujoco_gain, self.mujoco_velocity,
                           range_name="ctrlrange")

    def dynamixel(self, servo_lower=None, servo_upper=None) -> RangeBudget:
        """The rule on a servo chain: its Min/Max Position Limit (J,) rad (default: the
        config's, :func:`servo_range`), the config's stiffness (the MJCF's gain where it
        gives none), the servo's velocity feed-forward at its factory 0 (the position
        loop carries all the damping) and half a tick of Goal Position rounding."""
        if servo_lower is None or servo_upper is None:
            servo_lower, servo_upper = servo_range(self.robot)
        k = np.asarray(self.robot.stiffness, dtype=float)
        k = np.where(np.isfinite(k), k, self.mujoco_gain)
        return self.budget(servo_lower, servo_upper, k, self.torque.damping,
                           rounding=HALF_TICK, range_name="Min/Max Position Limit")


def servo_range(robot) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) (J,) rad: the goals each joint's servo takes as the config sets it
    (Position mode: its ``servo.range``, else the joint's range; -inf/inf in the
    multi-turn modes, whose +-256 turns no joint reaches, and for a joint without a
    servo)."""
    lo, hi = [], []
    for j in robot.joints:
        if j.servo is None or j.servo.mode != "position":
            lo.append(-np.inf)
            hi.append(np.inf)
        else:
            a, b = j.servo_span
            lo.append(a)
            hi.append(b)
    return np.array(lo, dtype=float), np.array(hi, dtype=float)


def allowed_limits(*budgets: RangeBudget) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) (J,) rad: the limits that keep the rule of every budget (each one's
    :meth:`RangeBudget.allowed`, the innermost)."""
    pairs = [b.allowed() for b in budgets]
    return (np.max([p[0] for p in pairs], axis=0), np.min([p[1] for p in pairs], axis=0))
