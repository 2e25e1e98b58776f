"""trajgen: smooth, checked joint trajectories for servo robot arms.

Keyframes become one piecewise cubic per joint (:class:`PiecewiseCubic`); the exact
checker proves before anything moves that the curve stays inside its keyframe brackets
and the robot's limits; the streamer sends it at a fixed rate to a Dynamixel bus or a
MuJoCo arm.

Every public call raises only the :class:`TrajgenError` family: a bad argument is an
:class:`InputError` (also a ValueError) naming it, its value and what was expected.
"""

from trajgen.check import (CheckReport, Violation, check_overshoot, check_robot,
                           check_trajectory)
from trajgen.errors import BackendError, CheckFailed, ConfigError, InputError, TrajgenError
from trajgen.kernels import (M_BEZIER3, M_CR, M_H, M_LERP, bernstein, bezier,
                             bezier_bernstein, bezier_to_power, bilerp, catmull_rom_segment,
                             hermite_basis, hermite_segment, lerp, nlerp, slerp)
from trajgen.keyframes import KeyframeController
from trajgen.piecewise import PiecewiseCubic
from trajgen.repair import TangentChange, repair_overshoot
from trajgen.robot import Joint, Robot, Servo, load_robot
from trajgen.splines import c2_spline, catmull_rom, hermite, linear, monotone
from trajgen.retiming import retime
from trajgen.timing import plan_times
from trajgen.live import (LiveTrajectory, Refused, State, Switch, plan_stop,
                          plan_to_goal)

#: The report's former name, kept working.
OvershootReport = CheckReport

__version__ = "0.1.0"

__all__ = [
    "BackendError", "CheckFailed", "ConfigError", "InputError", "TrajgenError",
    "M_BEZIER3", "M_CR", "M_H", "M_LERP", "bernstein", "bezier", "bezier_bernstein",
    "bezier_to_power", "bilerp", "catmull_rom_segment", "hermite_basis", "hermite_segment",
    "lerp", "nlerp", "slerp", "KeyframeController", "CheckReport", "OvershootReport",
    "Violation", "check_overshoot", "check_robot", "check_trajectory", "TangentChange",
    "repair_overshoot", "Joint", "Robot", "Servo", "load_robot", "PiecewiseCubic",
    "c2_spline", "catmull_rom", "hermite", "linear", "monotone", "plan_times", "retime",
    "LiveTrajectory", "Refused", "State", "Switch", "plan_stop", "plan_to_goal",
]
from trajgen.live_stream import Arm, ArmState, LiveStreamer, StreamFault, live  # noqa: E402,F401  (issue 11, L2)
