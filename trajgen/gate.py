"""The one policy by which a motion becomes a checked trajectory, for every command.

:func:`pass_gate` takes a loaded :class:`~trajgen.motion.Motion` and a :class:`Policy`
(retime, repair, allow overshoot) and returns a :class:`Gated`: the trajectory as it will
be played, its exact report, what was changed on the way, and, when it may not run, the
refusal, which names the flag that fixes it where one does.  ``trajgen check``, ``plot``
and ``run`` all call it, so a motion that one of them passes the others pass too.

The check is always *from rest*: a robot starts and stops at rest, so a closed loop
(``ends = "loop"``) played once jumps from and to rest, and that is a velocity jump.
Retiming comes first (it keeps positions), then the tangent repair (it keeps times).  A
limited tangent can raise a segment's acceleration, so with both asked a repaired curve
that breaks a limit again is retimed once more, now keeping its tangents: stretching a
Hermite segment scales each end's tangent-to-secant ratio down, never below zero, so it
stays inside the Fritsch-Carlson box and no bracket overshoot comes back.  The report
after all of it is the one that decides.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from trajgen.check import VIOLATION_KINDS, CheckReport, check_robot
from trajgen.bounds import check_duration, check_rate, check_segments, check_tick_count
from trajgen.errors import InputError, TrajgenError
from trajgen.motion import Motion, load_motion, retime_motion
from trajgen.piecewise import PiecewiseCubic, PiecewisePolynomial
from trajgen.repair import TangentChange, repair_overshoot
from trajgen.retiming import Retiming

#: How far (rad) the curve may leave a keyframe bracket before it counts as overshoot.
DEFAULT_TOLERANCE = 1e-9
#: The largest tolerance accepted, rad (about 6 degrees): beyond it the bracket check
#: says nothing, which --allow-overshoot says openly.
MAX_TOLERANCE = 0.1


@dataclass(frozen=True)
class Policy:
    """What may be done to a motion on its way to the arm.

    retime: stretch the segments that break a velocity or acceleration limit (by the
    least exact factor).  repair: limit the tangents at the keyframes that cause bracket
    overshoot.  allow_overshoot: run a curve that leaves its keyframe brackets (inside
    every limit) instead of refusing it.  tolerance: rad, see DEFAULT_TOLERANCE.
    """

    retime: bool = False
    repair: bool = False
    allow_overshoot: bool = False
    tolerance: float = DEFAULT_TOLERANCE

    def __post_init__(self):
        object.__setattr__(self, "tolerance", check_tolerance(self.tolerance))


@dataclass
class Gated:
    """A motion through the gate.

    motion: as loaded; trajectory: what will be played (retimed and repaired as asked);
    report: its exact check from rest; first_report: the loaded motion's check, before
    any change; retiming / changes: what :func:`retime_motion` and
    :func:`repair_overshoot` did (None / [] when not asked); hints: one-line remarks on
    the violations (a unit that makes them all disappear, a loop played once).
    """

    motion: Motion
    policy: Policy
    trajectory: PiecewiseCubic
    report: CheckReport
    first_report: CheckReport
    retiming: Retiming | None = None
    retimed: Motion | None = None
    changes: list[TangentChange] = field(default_factory=list)
    hints: list[str] = field(default_factory=list)
    #: whether :meth:`fix` may search (a trial inside the search does not search again)
    searches: bool = True
    #: the rate it will stream at (None: the robot's), for the tick-count bound
    rate_hz: float | None = None

    @property
    def overshoot(self) -> int:
        """Bracket violations left."""
        return self.report.count("bracket")

    @cached_property
    def refusal(self) -> str | None:
        """Why this may not be streamed, in one line, or None.  Hard violations always
        refuse; bracket overshoot refuses unless the policy allows it.  The line names
        the ``trajgen run`` flags that make the motion pass, found by passing it through
        the gate with them (:meth:`fix`), or says that none does and what would."""
        hard = self.report.hard
        if hard:
            kinds = [k for k in VIOLATION_KINDS if any(v.kind == k for v in hard)]
            counts = ", ".join(f"{sum(v.kind == k for v in hard)} {k}" for k in kinds)
            problem = f"{len(hard)} hard violation(s) ({counts})"
        elif self.overshoot and not self.policy.allow_overshoot:
            problem = (f"the curve leaves a keyframe bracket {self.overshoot} time(s) "
                       "(overshoot)")
        else:
            return None
        fix = self.fix(allow_overshoot=bool(hard))
        parts = [problem] + self.hints
        if fix:
            parts.append(f"{' '.join(fix)} makes it pass")
        if not hard:
            parts.append("--allow-overshoot runs it as it is")
        elif not fix and not self._may_search():
            parts.append(f"flags not tried on {self.trajectory.n_segments:,} segments "
                         "(--retime stretches what is too fast, --repair limits tangents "
                         "that overshoot)")
        elif not fix:
            parts.append("no flag makes it pass: " + _advice({v.kind for v in hard}))
        return "; ".join(parts)

    def _may_search(self) -> bool:
        """Whether :meth:`fix` searches: each trial is a whole pass through the gate, too
        slow to spend on advice beyond FIX_SEARCH_SEGMENTS."""
        return self.searches and self.trajectory.n_segments <= FIX_SEARCH_SEGMENTS

    def fix(self, *, allow_overshoot: bool = True) -> list[str] | None:
        """The fewest flags (of --retime, --repair and, when ``allow_overshoot``,
        --allow-overshoot) that, added to this policy, let the motion pass the gate; None
        when no combination does or the motion is too large to search (FIX_SEARCH_SEGMENTS)."""
        if not self._may_search():
            return None
        have = {"retime": self.policy.retime, "repair": self.policy.repair,
                "allow_overshoot": self.policy.allow_overshoot}
        for extra in _FIXES:
            if all(have[f] for f in extra) or (not allow_overshoot
                                                 and "allow_overshoot" in extra):
                continue
            trial = Policy(**{**have, **dict.fromkeys(extra, True)},
                           tolerance=self.policy.tolerance)
            if pass_gate(self.motion, trial, searches=False,
                         rate_hz=self.rate_hz).refusal is None:
                return ["--" + f.replace("_", "-") for f in extra if not have[f]]
        return None

    def to_dict(self) -> dict:
        """The report as ``--json`` prints it, with what was changed on the way."""
        out = self.report.to_dict()
        if self.retiming is not None:
            out["retimed"] = self.retiming.to_dict()
        if self.policy.repair:
            out["repaired"] = [c.to_dict() for c in self.changes]
        if self.retiming is not None or self.policy.repair:
            out["before"] = self.first_report.to_dict()
        out["refusal"] = self.refusal
        out["hints"] = list(self.hints)
        if self.motion.tool is not None:
            out["tool"] = self.motion.tool.to_dict(self.trajectory)
        return out


def check_tolerance(tolerance: Any, *, key: str = "tolerance") -> float:
    """``tolerance`` (rad) as a float in [0, MAX_TOLERANCE], else InputError at ``key``:
    NaN would silence the bracket check, and a huge one is --allow-overshoot unsaid."""
    real = isinstance(tolerance, (int, float, np.integer, np.floating)) and not isinstance(
        tolerance, (bool, np.bool_))
    number = float(tolerance) if real else None
    if number is None or not 0.0 <= number <= MAX_TOLERANCE:
        raise InputError("out of range", key=key, value=tolerance,
                         expected=f"a distance in rad in [0, {MAX_TOLERANCE:g}], e.g. 1e-9 "
                                  "(--allow-overshoot runs a curve that leaves its brackets)")
    return number


def check_bounds(motion: Motion, trajectory: PiecewiseCubic | None = None, *,
                 rate_hz: float | None = None) -> None:
    """The sizes of :mod:`trajgen.bounds` for a motion however it was made (a file, or
    Python): its trajectory's duration and segment count, its robot's rate, and its tick
    count at ``rate_hz`` (default: the robot's, the rate ``run`` streams at); an
    InputError naming the bound, else None.  load_motion refuses the same files first."""
    if not isinstance(motion, Motion):
        raise InputError("not a motion", key="motion", value=type(motion).__name__,
                         expected="a Motion (trajgen.motion.load_motion)")
    traj = motion.trajectory if trajectory is None else trajectory
    if not isinstance(traj, PiecewisePolynomial):
        raise InputError("not a trajectory", key="trajectory", value=type(traj).__name__,
                         expected="a PiecewiseCubic")
    file = motion.path
    check_segments(traj.times.size - 1, file=file, key="keyframes")
    duration = check_duration(float(traj.times[-1]) - float(traj.times[0]), file=file,
                              key="keyframes")
    robot_rate = check_rate(motion.robot.rate_hz, file=motion.robot.path, key="rate_hz")
    rate = robot_rate if rate_hz is None else check_rate(rate_hz, key="rate_hz")
    check_tick_count(duration, rate, file=file)


def check_motion(motion: Motion, trajectory: PiecewiseCubic | None = None, *,
                 tolerance: float = DEFAULT_TOLERANCE,
                 rate_hz: float | None = None) -> CheckReport:
    """The gate's check of a motion's trajectory (or of ``trajectory``): the robot's
    limits, from rest, after :func:`check_bounds` (an absurd motion is refused, not
    checked; ``rate_hz`` as there)."""
    check_bounds(motion, trajectory, rate_hz=rate_hz)
    traj = motion.trajectory if trajectory is None else trajectory
    tolerance = check_tolerance(tolerance)
    report = check_robot(traj, motion.robot, tolerance=tolerance, from_rest=True)
    if motion.tool is not None:          # a tool-space motion: its path and deviation too
        report = motion.tool.checked(traj, report, tolerance)
    return report


#: The violations --retime stretches away (dividing velocities by s, accelerations and
#: their jumps by s^2, jerks by s^3).
RETIMED_KINDS = ("velocity", "acceleration", "jerk", "acceleration_jump")
#: Most segments :meth:`Gated.fix` searches flags for (up to five gate passes each)
FIX_SEARCH_SEGMENTS = 20_000
#: Flag sets :meth:`Gated.fix` tries, fewest and least intrusive first.
_FIXES = (("repair",), ("retime",), ("retime", "repair"), ("allow_overshoot",),
          ("retime", "allow_overshoot"))


def _advice(kinds: set[str]) -> str:
    """What the author can do about hard violations no flag fixes (bracket overshoot
    always has one: --allow-overshoot)."""
    out = []
    if "position" in kinds:
        out.append("move the keyframes inside the joint limits, or away from them where "
                   "the curve passes a keyframe near a limit")
    if "velocity_jump" in kinds:
        out.append("start and end at rest and give every keyframe one velocity")
    if kinds & {"velocity", "acceleration", "jerk"}:
        out.append("space the keyframes further apart")
    if "tool_deviation" in kinds:
        out.append("add keyframes where the tool path bends, or raise the motion's "
                   "tolerance")
    if "acceleration_jump" in kinds:
        out.append("give the keyframes no times and kind = 'hermite': on this robot they are "
                   "planned as S-curves, with no acceleration jump anywhere (kind = 'c2' "
                   "removes the jumps at inner keyframes, not where it starts and stops)")
    return "; ".join(out)


def pass_gate(motion: Motion, policy: Policy = Policy(), *, searches: bool = True,
              rate_hz: float | None = None) -> Gated:
    """Check ``motion``, retime and repair it as ``policy`` allows, and say whether it
    may run (see :class:`Gated`).  searches: whether a refusal looks for the flags that
    would fix it (and for hints); rate_hz: the rate it will stream at (default: the
    robot's), for the tick-count bound."""
    if not isinstance(policy, Policy):
        raise InputError("not a policy", key="policy", value=type(policy).__name__,
                         expected="a trajgen.gate.Policy")
    tol = policy.tolerance
    first = check_motion(motion, tolerance=tol, rate_hz=rate_hz)
    gated = Gated(motion, policy, motion.trajectory, first, first, searches=searches,
                  rate_hz=rate_hz)
    cannot = None                  # why --retime could not be taken, if it could not
    if policy.retime:
        retimed = _retime(motion, motion, None, tol, rate_hz)
        if isinstance(retimed, str):
            cannot = retimed
        else:
            gated.retiming, gated.retimed, gated.report = retimed
            gated.trajectory = gated.retimed.trajectory
    if policy.repair and gated.report.count("bracket"):
        gated.trajectory, gated.changes = repair_overshoot(gated.trajectory, tolerance=tol)
        gated.report = check_motion(motion, gated.trajectory, tolerance=tol,
                                    rate_hz=rate_hz)
        if (gated.retiming is not None
                and any(gated.report.count(k) for k in RETIMED_KINDS)):
            again = _retime(motion, gated.retimed, gated.trajectory, tol, rate_hz)
            if isinstance(again, str):
                cannot = again
            else:
                first_retiming = gated.retiming
                again_timing, gated.retimed, gated.report = again
                gated.retiming = Retiming(first_retiming.old_times, again_timing.new_times,
                                          again_timing.trajectory, again_timing.velocities,
                                          again_timing.report,
                                          first_retiming.stretch * again_timing.stretch)
                gated.trajectory = gated.retimed.trajectory
    gated.hints = _hints(motion, gated.report, tol) if searches else []
    if cannot is not None:
        gated.hints.append(cannot)
    return gated


def _retime(motion: Motion, source: Motion, trajectory: PiecewiseCubic | None,
            tolerance: float, rate_hz: float | None):
    """--retime of ``source`` (or of ``trajectory`` through its keyframes): (Retiming,
    retimed Motion, its check), or one line saying why it cannot be played: a stretch
    past the bounds of :mod:`trajgen.bounds` (longer than a day, more ticks than a run
    takes; an acceleration-jump bound of 0 asks that of any curve that jumps) is no
    motion to stream, and the motion as it is still stands, refused for what it breaks."""
    try:
        retiming, retimed = retime_motion(source, trajectory)
        return retiming, retimed, check_motion(motion, retimed.trajectory,
                                               tolerance=tolerance, rate_hz=rate_hz)
    except InputError as err:
        value = f"{err.value:.6g}" if isinstance(err.value, float) else str(err.value)
        expected = f"; expected {err.expected}" if err.expected else ""
        return f"--retime cannot make it pass: retimed, {err.problem}: {value}{expected}"


def _hints(motion: Motion, report: CheckReport, tolerance: float) -> list[str]:
    hints = []
    hard = report.hard
    if any(v.kind == "position" for v in hard) and motion.path is not None:
        other = "deg" if motion.units == "rad" else "rad"
        try:
            again = load_motion(motion.path, motion.robot, units=other,
                                speed=motion.time_speed if motion.timed else motion.speed,
                                data=motion.data)
        except TrajgenError:
            again = None
        if again is not None and not check_motion(again, tolerance=tolerance).hard:
            hints.append(f"all {len(hard)} hard violation(s) disappear with the keyframes "
                         f"read in {other}: did you mean units = {other!r}? (these were "
                         f"read in {motion.units})")
    if motion.trajectory.periodic and any(v.kind == "velocity_jump" for v in hard):
        hints.append("a closed loop (ends = 'loop') starts and stops moving: to play it on "
                     "the arm, drop the repeated last keyframe and use playback = 'loop' "
                     "with cycles = N (clamped ends: from rest, to rest)")
    return hints
