"""trajgen: smooth, checked joint trajectories for servo robot arms.

Keyframes become one piecewise cubic per joint (:class:`PiecewiseCubic`); the exact
checker proves before anything moves that the curve stays inside its keyframe brackets
and the robot's limits; the streamer sends it at a fixed rate to a Dynamixel bus or a
MuJoCo arm.

Every public call raises only the :class:`TrajgenError` family: a bad argument is an
:class:`InputError` (also a ValueError) naming it, its value and what was expected.

The public names load with the module that defines them, on first use (PEP 562):
``import trajgen`` itself imports no numeric module, so the ``trajgen`` command can
install its signal handlers before numpy loads (:mod:`trajgen.signals`).
``from trajgen import hermite``, ``trajgen.hermite(...)``, ``dir(trajgen)`` and
``__all__`` work as if everything had been imported here.
"""

from __future__ import annotations

import importlib
import sys
import types

TYPE_CHECKING = False         # typing.TYPE_CHECKING, without importing typing

__version__ = "0.1.0"

#: the module that defines each public name
_EXPORTS = {
    "trajgen.check": ("CheckReport", "Violation", "check_overshoot", "check_robot",
                      "check_trajectory"),
    "trajgen.errors": ("BackendError", "CheckFailed", "ConfigError", "InputError",
                       "TrajgenError"),
    "trajgen.kernels": ("M_BEZIER3", "M_CR", "M_H", "M_LERP", "bernstein", "bezier",
                        "bezier_bernstein", "bezier_to_power", "bilerp", "catmull_rom_segment",
                        "hermite_basis", "hermite_segment", "lerp", "nlerp", "slerp"),
    "trajgen.keyframes": ("KeyframeController",),
    "trajgen.piecewise": ("PiecewiseCubic", "PiecewisePolynomial", "PiecewiseQuintic"),
    "trajgen.repair": ("TangentChange", "repair_overshoot"),
    "trajgen.robot": ("Joint", "Robot", "Servo", "load_robot"),
    "trajgen.splines": ("c2_spline", "catmull_rom", "hermite", "linear", "monotone"),
    "trajgen.retiming": ("retime",),
    "trajgen.timing": ("plan_times",),
    "trajgen.live": ("LiveTrajectory", "Refused", "State", "Switch", "plan_stop",
                     "plan_to_goal", "plan_to_goal_jerk", "plan_to_velocity"),
    "trajgen.live_stream": ("Arm", "ArmState", "LiveStreamer", "StreamFault", "live"),
}
#: name -> (module, the name there)
_WHERE = {name: (module, name) for module, names in _EXPORTS.items() for name in names}
#: the report's former name, kept working
_WHERE["OvershootReport"] = ("trajgen.check", "CheckReport")

__all__ = [
    "BackendError", "CheckFailed", "ConfigError", "InputError", "TrajgenError",
    "M_BEZIER3", "M_CR", "M_H", "M_LERP", "bernstein", "bezier", "bezier_bernstein",
    "bezier_to_power", "bilerp", "catmull_rom_segment", "hermite_basis", "hermite_segment",
    "lerp", "nlerp", "slerp", "KeyframeController", "CheckReport", "OvershootReport",
    "Violation", "check_overshoot", "check_robot", "check_trajectory", "TangentChange",
    "repair_overshoot", "Joint", "Robot", "Servo", "load_robot", "PiecewiseCubic",
    "PiecewisePolynomial", "PiecewiseQuintic",
    "c2_spline", "catmull_rom", "hermite", "linear", "monotone", "plan_times", "retime",
    "LiveTrajectory", "Refused", "State", "Switch", "plan_stop", "plan_to_goal",
    "plan_to_goal_jerk", "plan_to_velocity",
]


def __getattr__(name: str):
    where = _WHERE.get(name)
    if where is None:
        if name.startswith("__"):
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        # a submodule (``import trajgen; trajgen.check.check_overshoot``, which the eager
        # import this package once did made work for the modules it loaded)
        try:
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    module, attr = where
    value = getattr(importlib.import_module(module), attr)
    if name != "live":
        globals()[name] = value          # found directly from now on
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))


class _Package(types.ModuleType):
    """This package's module type, for one name: ``trajgen.live`` is the function
    (:func:`trajgen.live_stream.live`), also once the submodule :mod:`trajgen.live` is
    imported, which sets the package's attribute of that name to the submodule."""

    @property
    def live(self):
        return self.__dict__.get("_live_override") or __getattr__("live")

    @live.setter
    def live(self, value) -> None:
        if not (isinstance(value, types.ModuleType) and value.__name__ == "trajgen.live"):
            self.__dict__["_live_override"] = value      # a caller's own (a test's patch)


sys.modules[__name__].__class__ = _Package

if TYPE_CHECKING:  # what type checkers and editors see: the names, eagerly
    from trajgen.check import (CheckReport, Violation, check_overshoot, check_robot,
                               check_trajectory)
    from trajgen.check import CheckReport as OvershootReport
    from trajgen.errors import (BackendError, CheckFailed, ConfigError, InputError,
                                TrajgenError)
    from trajgen.kernels import (M_BEZIER3, M_CR, M_H, M_LERP, bernstein, bezier,
                                 bezier_bernstein, bezier_to_power, bilerp,
                                 catmull_rom_segment, hermite_basis, hermite_segment, lerp,
                                 nlerp, slerp)
    from trajgen.keyframes import KeyframeController
    from trajgen.live import (LiveTrajectory, Refused, State, Switch, plan_stop,
                              plan_to_goal, plan_to_goal_jerk, plan_to_velocity)
    from trajgen.live_stream import Arm, ArmState, LiveStreamer, StreamFault, live
    from trajgen.piecewise import PiecewiseCubic, PiecewisePolynomial, PiecewiseQuintic
    from trajgen.repair import TangentChange, repair_overshoot
    from trajgen.retiming import retime
    from trajgen.robot import Joint, Robot, Servo, load_robot
    from trajgen.splines import c2_spline, catmull_rom, hermite, linear, monotone
    from trajgen.timing import plan_times
