"""MuJoCo backend: the arm as a physics simulation with servo-like position actuators.

The model is the robot config's ``[model] mjcf`` (``sim/models/wx250s.xml`` for the
WidowX 250 6DOF) or any MJCF path, used unchanged:

* Joint map: robot joint ``j`` is the MJCF joint ``Robot.mjcf_joint_names[j]`` (its
  ``mjcf_joint``, else ``[model] joint_prefix`` + its name), so one motion file serves
  every model of the arm.
* Drives: each mapped joint needs a position actuator, whatever its gains: ``<position>``,
  or ``<general>`` with gaintype fixed, biastype affine and bias (0, -kp, -kv).  Its gear
  g is honoured (the actuator pulls its length g*q towards ctrl, so ctrl = g * setpoint);
  several on one joint all get the setpoint; a ctrlrange must cover the joint limits
  (MuJoCo would clip setpoints silently).  An optional torque actuator ``<joint>_ff``
  takes the velocity feed-forward in rad/s (its gear scales it to N m).  A joint with
  only motor or velocity actuators, none at all, or an arm moved through mocap bodies is
  refused, naming the joint and what is missing.
* Initial state: the keyframe ``[model] keyframe`` (name or index; default the one named
  "home", else the model's only keyframe, else qpos0) gives qpos, qvel, act, ctrl and the
  mocap poses (``mj_resetDataKeyframe``); the ``initial`` option then overrides the
  robot's joints.  Every actuator trajgen does not drive (a gripper, another arm, a
  tendon actuator) is held at that keyframe's ctrl for the whole run; a keyframe that
  gives no ctrl (all zero) or qpos0 holds each position actuator's joint where it starts
  (see :func:`~trajgen.backends.mujoco.model.reset_to_keyframe`).
* ``position_p_gain``: the X-series Position P Gain register (84; factory 800).  The
  model's kp only stands for a register value if the model says which one, as
  ``<custom><numeric name="trajgen_position_p_gain" data="800"/></custom>`` (our
  ``sim/models/wx250s.xml`` does); the option then scales every driven kp (and kv) by
  gain / declared.  On a model that does not declare it the option is refused.
* Feed-forward (on unless the robot config says ``feedforward = false`` or the option
  ``feedforward`` is off, ``--no-feedforward``): each setpoint is offset so the position
  actuators give the torque the planned motion needs (:mod:`trajgen.feedforward`); the
  start pose is held with the offset that holds it at rest (no sag).
* Tool site: ``[model] tool_site`` (default "tool_tip"); a named site missing from the
  model is an error listing its sites; without the default one there is no tool path.

Clocks:
  lockstep  each :meth:`MujocoBackend.write` advances the simulation by exactly one control
            period (the timestep is shortened, if needed, so a period is a whole number of
            steps); as fast as the CPU allows.
  realtime  the simulation follows the wall clock: every read or write first integrates up
            to the time elapsed since :meth:`open`, holding the previous setpoint.

Divergence: when MuJoCo finds a NaN, Inf or huge qpos, qvel or qacc it resets the state
and counts a warning.  The backend reads those counters: a divergence during the settle
before time 0 or while streaming is a fault (every later read and write reports it)
naming what went bad and at which joint.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from trajgen.backends.base import (OK, Backend, BackendOption, CycleResult, JointState, fault,
                                   float_option)
from trajgen.backends.mujoco.model import (has_display, import_mujoco, reset_to_keyframe,
                                           robot_model, tool_path)
from trajgen.backends.mujoco.video import VideoRecorder, check_video_path
from trajgen.errors import BackendError
from trajgen.feedforward import feedforward_option, mujoco_feedforward
from trajgen.robot import Robot

_QACC, _QVEL, _QPOS = ("mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS")
#: The warnings MuJoCo counts when it resets a state gone bad, acceleration first
_RESETS = (_QACC, _QVEL, _QPOS)

#: The X-series factory Position P Gain (register 84); sim/models/wx250s.xml's kp are for it.
DEFAULT_P_GAIN = 800
#: The MJCF ``<custom><numeric>`` that declares which Position P Gain a model's kp are for
P_GAIN_NUMERIC = "trajgen_position_p_gain"


class MujocoBackend(Backend):
    """The robot simulated in MuJoCo (see the module docstring for the clocks).

    Options: ``mjcf`` (path; default the robot's ``mjcf``), ``initial`` ((J,) rad start
    pose of the robot's joints; default the initial keyframe's, see the module docstring;
    held and settled under gravity for ``settle_s`` before time 0), ``position_p_gain``
    (the servos' Position P Gain register; kp is the model's times gain / the gain the
    model declares, refused on a model that declares none), ``video`` (a ``.gif`` or
    ``.mp4`` path rendered offscreen after the run, EGL without a display; ``.mp4`` needs
    imageio-ffmpeg, the ``video`` extra; each frame shows ``video_title`` and the
    simulation time, the camera framing the arm, see
    :func:`trajgen.backends.mujoco.video.framing_camera`), ``view`` (the interactive
    viewer, needs a display).
    """

    name = "mujoco"
    clocks = ("lockstep", "realtime")
    #: stepping the physics waits on nothing else: a realtime stream may take SCHED_FIFO
    realtime_scheduling = True
    max_rate_hz = 5000.0
    options = {
        "mjcf": BackendOption("MJCF model instead of the robot config's", "PATH", "",
                              "the robot config's [model] mjcf"),
        "initial": BackendOption("start pose, comma-separated, in joint order", "Q1,Q2,...",
                                 "rad", "the model's keyframe: [model] keyframe, else "
                                 "'home', else its only one, else qpos0"),
        "video": BackendOption("record an offscreen .gif or .mp4 of the run (MUJOCO_GL=egl "
                               "without a display; .mp4 needs pip install "
                               "'trajgen[video]')", "OUT.gif|OUT.mp4", "", "none"),
        "video_title": BackendOption("name burnt into the top of every video frame, with "
                                     "the time", "TEXT", "",
                                     "the robot's name and the video file's"),
        "view": BackendOption("open the interactive viewer (needs a display; any value "
                              "opens it, as --view does)", "on", "", "not opened"),
        "feedforward": BackendOption("offset each setpoint by the torque the plan needs "
                                     "from the model's inverse dynamics", "on|off", "",
                                     "on, unless the robot config says feedforward = "
                                     "false"),
        "position_p_gain": BackendOption(
            "X-series Position P Gain register: kp scales with it from the gain the MJCF "
            f"declares (<custom><numeric name=\"{P_GAIN_NUMERIC}\" data=\"800\"/>)", "GAIN",
            "", f"the MJCF's kp (the factory gain {DEFAULT_P_GAIN})"),
    }

    def __init__(self, robot: Robot, *, rate_hz: float, clock: str | None = None,
                 stop_policy: str = "hold", mjcf: str | os.PathLike | None = None,
                 initial: ArrayLike | str | None = None,
                 video: str | os.PathLike | None = None,
                 view: bool = False, settle_s: float = 2.0,
                 video_title: str | None = None,
                 position_p_gain: float | str | None = None,
                 feedforward: bool | str | None = None):
        super().__init__(robot, rate_hz=rate_hz, clock=clock, stop_policy=stop_policy)
        given = mjcf is not None
        mjcf = mjcf if given else robot.mjcf
        if mjcf is None:
            raise BackendError("the robot config names no MJCF model and none was given",
                               key="model.mjcf", expected="a path to an MJCF file")
        self.mjcf = Path(mjcf)
        if given:
            try:
                self.model, self.map = robot_model(robot, self.mjcf)
            except BackendError as exc:
                # the --mjcf argument pointed at the model, not the robot config's key
                raise BackendError(str(exc), key="mjcf") from None     # str(exc) has the path
        else:
            self.model, self.map = robot_model(robot)
        if initial is not None:
            try:
                if isinstance(initial, str):
                    initial = [float(x) for x in initial.split(",")]
                initial = np.asarray(initial, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise BackendError("initial pose is not a list of numbers", key="initial",
                                   value=initial, expected=f"{self.n_joints} comma-separated "
                                   "rad in joint order") from None
            if initial.shape != (self.n_joints,):
                raise BackendError("initial pose has the wrong length", key="initial",
                                   value=initial.tolist(), expected=f"{self.n_joints} values")
            lo, hi = self.map.range[:, 0], self.map.range[:, 1]
            bad = ~(np.isfinite(initial) & (initial >= lo) & (initial <= hi))
            if bad.any():
                j = int(np.flatnonzero(bad)[0])
                raise BackendError(f"initial pose of {self.joint_names[j]} is outside the "
                                   "model's joint range", key="initial",
                                   value=float(initial[j]),
                                   expected=f"{lo[j]:g} <= value <= {hi[j]:g} rad")
        self.initial = initial
        self.video = None if video is None else check_video_path(video)
        self.video_title = (video_title if video_title is not None else
                            None if self.video is None else f"{robot.name}: {self.video.stem}")
        self.view = bool(view)
        if self.view and not has_display():
            raise BackendError("the viewer needs a display and neither DISPLAY nor "
                               "WAYLAND_DISPLAY is set", key="view", expected="--video OUT.gif "
                               "for an offscreen recording")
        self.settle_s = float(settle_s)
        if position_p_gain is not None:
            self._scale_p_gain(position_p_gain)
        if feedforward_option(feedforward, robot.feedforward):
            # after the gains are settled: the law reads them
            self.feedforward = mujoco_feedforward(self.model, self.map, robot, self.rate_hz)
        else:
            self.feedforward_note = "feed-forward off"
        self._offset = np.zeros(self.n_joints)
        # Whole steps per control period: shorten the nominal timestep to divide it.
        nominal = float(self.model.opt.timestep)
        self.substeps = max(1, math.ceil(self.period / nominal - 1e-9))
        self.model.opt.timestep = self.period / self.substeps
        self.data = None
        #: the video being recorded (after open), or None
        self.recorder: VideoRecorder | None = None
        #: called as ``video_progress(frames rendered, frames)`` while close() renders the
        #: video (set by a command that shows it)
        self.video_progress = None
        self._viewer = None

    def _scale_p_gain(self, position_p_gain) -> None:
        """A stiffer (or softer) firmware loop: the driven actuators' kp and kv scale by
        gain / the gain the model declares its kp for."""
        gain = float_option("position_p_gain", position_p_gain, 0.0, 16383.0, above=True,
                            unit=" (the Position P Gain register)")
        m, mujoco = self.model, import_mujoco()
        k = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, P_GAIN_NUMERIC)
        declared = float(m.numeric_data[m.numeric_adr[k]]) if k >= 0 else math.nan
        if not (math.isfinite(declared) and declared > 0):
            raise BackendError(
                f"{self.mjcf.name} does not say which Position P Gain register its "
                "actuators' kp stand for, so a gain cannot be turned into kp",
                key="position_p_gain", value=position_p_gain,
                expected=f'the MJCF to declare it, <custom><numeric name="{P_GAIN_NUMERIC}" '
                         'data="800"/></custom> (in a wrapper MJCF that <include>s it), or '
                         "no position_p_gain")
        acts = self.map.actuators
        self.model.actuator_gainprm[acts, 0] *= gain / declared
        self.model.actuator_biasprm[acts, 1:3] *= gain / declared

    # -- lifecycle -------------------------------------------------------------------
    def open(self) -> None:
        mujoco = import_mujoco()
        self.data = data = mujoco.MjData(self.model)
        # qpos, qvel, act, ctrl and mocap of the keyframe: the actuators we do not drive
        # (a gripper, the other arm) keep its ctrl for the whole run
        reset_to_keyframe(self.model, data, self.map.keyframe)
        if self.initial is not None:
            data.qpos[self.map.qpos] = self.initial
        start = data.qpos[self.map.qpos].copy()
        self._offset = np.zeros(self.n_joints)
        if self.feedforward is not None:
            # held at rest with the offset that holds it there (within the ctrlrange)
            law = self.feedforward.law
            self._offset = np.clip(start + self.feedforward.at_rest(start), law.lower,
                                   law.upper) - start
        data.ctrl[self.map.actuators] = self.map.ctrl(start + self._offset)
        # The arm has been holding its start pose: let it settle under gravity (the servo
        # loop's steady-state sag) before time 0, instead of dropping at the first tick.
        # MuJoCo's counters of the resets it makes when the state goes bad (a NaN, Inf or
        # huge qpos, qvel or qacc): the one sign of a divergence
        warning = data.warning
        self._resets = tuple(warning[int(getattr(mujoco.mjtWarning, w))] for w in _RESETS)
        self._qacc_resets = self._resets[0]
        self._fault = ""
        settle = int(math.ceil(self.settle_s / self.model.opt.timestep))
        mujoco.mj_step(self.model, data, settle)
        if self._diverged():
            self._fault = self._divergence(f"during the {self.settle_s:g} s settle before "
                                           "the motion (the arm held its start pose)")
        data.time = 0.0
        mujoco.mj_forward(self.model, data)
        self._mj_step = mujoco.mj_step
        self._pos_act, self._vel_act = self.map.position_act, self.map.velocity_act
        if not self.map.direct:
            self._pos_act = self.map.actuators
            self._gear, self._rows = self.map.actuator_gear, self.map.actuator_joint
        if self.video is not None:
            self.recorder = VideoRecorder(self.model, self.video, self.video_title or "",
                                          self.rate_hz)
            self.recorder.open()
        if self.view:
            import mujoco.viewer
            self._viewer = mujoco.viewer.launch_passive(self.model, data)
        if (self.clock == "lockstep" and self.recorder is None and self._viewer is None
                and not self._fault):
            self.write = self._write_lockstep
        self._t_open = time.perf_counter()
        self.is_open = True

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        if self.recorder is not None:
            self.recorder.save(self.video_progress)   # once: it lets go of its renderer
        self.is_open = False

    # -- hot path --------------------------------------------------------------------
    #: Realtime clock: the most wall time (s) one call may integrate to catch up.  A
    #: simulation further behind has not been keeping up with the wall clock (or nobody
    #: called for that long); stepping it all at once would make the next call later
    #: still, so it is a fault instead.
    MAX_CATCH_UP_S = 5.0

    def _diverged(self) -> bool:
        """Whether MuJoCo has reset the state since open() (the counters only grow)."""
        return any(w.number for w in self._resets)

    def _divergence(self, when: str) -> str:
        """The fault of a divergence: what MuJoCo found bad, where, and ``when``."""
        model = self.model
        names = {_QACC: "acceleration", _QVEL: "velocity", _QPOS: "position"}
        kind, stat = next((k, w) for k, w in zip(_RESETS, self._resets) if w.number)
        i = int(stat.lastinfo)
        if kind == _QPOS:           # a qpos index: the joint whose qpos holds it
            jid = int(np.flatnonzero(model.jnt_qposadr <= i)[-1]) if model.njnt else -1
        else:                       # a dof index
            jid = int(model.dof_jntid[i]) if 0 <= i < model.nv else -1
        joint = model.joint(jid).name if jid >= 0 else ""
        robot = ""
        if joint in self.map.names:
            robot_name = self.joint_names[self.map.names.index(joint)]
            robot = f" (robot joint {robot_name!r})" if robot_name != joint else ""
        at = f" at MJCF joint {joint!r}{robot}" if joint else ""
        return (f"simulation diverged {when}: MuJoCo found a NaN, Inf or huge "
                f"{names[kind]}{at} and reset the state ({stat.number} time(s)); the "
                "model is unstable there (gains too stiff for its masses and timestep, "
                "or a start pose in collision)")

    def _advance_to_wall_clock(self) -> str:
        """Integrate up to the wall time since open(); "" or the reason it cannot.

        A divergence or a simulation that has fallen too far behind is latched: every
        later call reports the same reason without stepping again."""
        if self._fault:
            return self._fault
        before = self.data.time
        behind = (time.perf_counter() - self._t_open) - before
        if behind > self.MAX_CATCH_UP_S and self.data.time > 0.0:
            self._fault = (f"simulation fell {behind:.2f} s behind the wall clock "
                           f"at t={before:.4f} s (the CPU cannot keep up)")
            return self._fault
        n = int(behind / self.model.opt.timestep)
        if n > 0:
            self._mj_step(self.model, self.data, n)
            if self._diverged():
                self._fault = self._divergence(f"after t={before:.4f} s")
        return self._fault

    def read(self) -> JointState:
        problem = self._advance_to_wall_clock() if self.clock == "realtime" else self._fault
        d = self.data
        return JointState(d.qpos[self.map.qpos].copy(), d.qvel[self.map.dof].copy(), d.time,
                          problem)

    def write(self, positions: np.ndarray, velocities: np.ndarray | None = None,
              offset: np.ndarray | None = None) -> CycleResult:
        d = self.data
        if offset is not None:
            positions = positions + offset
            self._offset = offset
        elif self.feedforward is not None:
            self._offset = self._offset * 0.0
        if self.clock == "realtime":
            problem = self._advance_to_wall_clock()
            if problem:
                return fault(problem)
        d.ctrl[self._pos_act] = (positions if self.map.direct
                                 else self._gear * positions[self._rows])
        if velocities is not None and self._vel_act is not None:
            d.ctrl[self._vel_act] = velocities
        if self.clock == "lockstep":
            if self._fault:
                return fault(self._fault)
            before = d.time
            self._mj_step(self.model, d, self.substeps)
            if self._diverged():
                self._fault = self._divergence(f"after t={before:.4f} s")
                return fault(self._fault)
        if self.recorder is not None:
            self.recorder.tick(d)
        if self._viewer is not None:
            self._viewer.sync()
        return OK

    def _write_lockstep(self, positions: np.ndarray, velocities: np.ndarray | None = None,
                        offset: np.ndarray | None = None) -> CycleResult:
        # write() for the lockstep clock without video or viewer: the hot path, kept short.
        d = self.data
        if offset is not None:
            positions = positions + offset
            self._offset = offset
        elif self.feedforward is not None:
            self._offset = self._offset * 0.0
        d.ctrl[self._pos_act] = (positions if self.map.direct
                                 else self._gear * positions[self._rows])
        if velocities is not None and self._vel_act is not None:
            d.ctrl[self._vel_act] = velocities
        before = d.time
        self._mj_step(self.model, d, self.substeps)
        # a bad acceleration is where a divergence shows first (a huge qvel or qpos
        # follows from one): one counter here, every counter off the hot path
        if self._qacc_resets.number:
            self._fault = self._fault or self._divergence(f"after t={before:.4f} s")
            return fault(self._fault)
        return OK

    def stop(self, policy: str | None = None) -> CycleResult:
        policy = policy or self.stop_policy
        if self.data is None:
            return OK
        if self.map.velocity_act is not None:
            self.data.ctrl[self.map.velocity_act] = 0.0
        if policy == "torque_off":
            # No torque from our actuators: zero their gains on this backend's model copy.
            acts = np.r_[self.map.actuators,
                         [] if self.map.velocity_act is None
                         else np.arange(self.model.nu)[self.map.velocity_act]].astype(int)
            self.model.actuator_gainprm[acts, 0] = 0.0
            self.model.actuator_biasprm[acts, :3] = 0.0
        return OK

    # -- extras ------------------------------------------------------------------------
    def held_setpoint(self) -> np.ndarray | None:
        if self.data is None:
            return None
        return self.data.ctrl[self.map.position_act] / self.map.position_gear - self._offset

    def held_offset(self) -> np.ndarray | None:
        return None if self.data is None else self._offset.copy()

    def tool_position(self) -> np.ndarray | None:
        if self.map.tool_site < 0:
            return None
        return self.data.site_xpos[self.map.tool_site].copy()

    def tool_path(self, positions: np.ndarray) -> np.ndarray | None:
        """Forward kinematics of the tool site for joint positions (N, J) rad -> (N, 3) m."""
        return tool_path(self.model, self.map, positions)
