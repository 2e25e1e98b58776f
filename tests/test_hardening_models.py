"""Issue 19 F, one door for every robot/model rule: a robot config whose ``[model]`` MJCF
cannot carry it (limits beyond the MJCF joint ranges or the actuators' ctrlranges, a
keyframe or tool site the model lacks, joints driven only by motors or through mocap, no
such file) is refused by ``check``, ``plot``, ``run``, ``live``, ``teach`` and
``emulate`` alike: exit 2, the same one line naming the config and its key, nothing
opened, nothing written.  A robot without ``[model]`` reads no model (MuJoCo is not even
imported).  Cases run in the adversarial sandbox (tests/adversarial), whose spy sees
every backend's open."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "adversarial"))
from corpus import (DROP, ROOT, assert_bad_input, motion_doc, mutate,  # noqa: E402
                    robot_doc, to_toml)

THIRD = ROOT / "tests" / "third_party"
ALOHA_MOCAP_XML = THIRD / "gym_aloha" / "bimanual_viperx_end_effector_transfer_cube.xml"

#: a two-link arm (joints a, b: hinges, range [-2, 2] rad) with ``actuators``
ARM_XML = """<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="l1">
      <joint name="a" type="hinge" axis="0 0 1" damping="0.5" range="-2 2"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.3"/>
      <body name="l2" pos="0.2 0 0">
        <joint name="b" type="hinge" axis="0 0 1" damping="0.5" range="-2 2"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.2"/>
        <site name="tool_tip" pos="0.2 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>{actuators}</actuator>
</mujoco>"""
ARM_JOINTS = [{"name": n, "lower": -1.5, "upper": 1.5, "max_velocity": 2.0,
               "max_acceleration": 8.0, "servo": {"id": i + 1, "model": "XM430-W350"}}
              for i, n in enumerate("ab")]


def _arm(tmp_path: Path, actuators: str) -> dict:
    (tmp_path / "arm.xml").write_text(ARM_XML.format(actuators=actuators))
    return {"name": "arm", "bus": {"port": "/dev/ttyDXL", "baud": 1000000},
            "model": {"mjcf": "arm.xml"}, "joints": ARM_JOINTS}


def _aloha_mocap(tmp_path: Path) -> dict:
    """tests/user_mjcf/aloha_left.toml's map on gym-aloha's end-effector scene, whose
    arms move through mocap bodies: its joints have no actuator."""
    doc = robot_doc()
    doc["model"] = {"mjcf": str(ALOHA_MOCAP_XML), "joint_prefix": "vx300s_left/"}
    for j in doc["joints"]:
        j["lower"], j["upper"] = -1.0, 1.0
    return doc


# (id, robot document (made in tmp_path), the key the error names, words it says)
CASES = [
    ("limit-beyond-range",
     lambda tmp: mutate(robot_doc(), ("joints", 2, "upper"), 2.5),
     "joints[2].upper", "above the range [-2.14675, 1.6057] rad of MJCF joint 'elbow'"),
    ("lower-beyond-range",
     lambda tmp: mutate(robot_doc(), ("joints", 1, "lower"), -2.0),
     "joints[1].lower", "below the range"),
    ("keyframe-missing",
     lambda tmp: mutate(robot_doc(), ("model", "keyframe"), "kitchen"),
     "model.keyframe", "no keyframe named 'kitchen'"),
    ("keyframe-index",
     lambda tmp: mutate(robot_doc(), ("model", "keyframe"), 4),
     "model.keyframe", "no keyframe with index 4"),
    ("tool-site-missing",
     lambda tmp: mutate(robot_doc(), ("model", "tool_site"), "nib"),
     "model.tool_site", "no site named 'nib'"),
    ("mjcf-missing",
     lambda tmp: mutate(robot_doc(), ("model", "mjcf"), "nowhere.xml"),
     "model.mjcf", "MJCF file not found"),
    ("joint-not-in-model",
     lambda tmp: mutate(robot_doc(), ("joints", 0, "mjcf_joint"), "base_yaw"),
     "joints[0].mjcf_joint", "is not in the model"),
    ("motor-only",
     lambda tmp: _arm(tmp, '<motor joint="a"/><motor joint="b"/>'),
     "model.mjcf", "has no position actuator, only"),
    ("velocity-only",
     lambda tmp: _arm(tmp, '<velocity joint="a" kv="2"/><position joint="b" kp="5"/>'),
     "model.mjcf", "(velocity)"),
    ("ctrlrange-narrower",
     lambda tmp: _arm(tmp, '<position joint="a" kp="5"/>'
                           '<position joint="b" kp="5" ctrlrange="-1 1"/>'),
     "joints[1].lower", "clamps setpoints to [-1, 1] rad"),
    ("mocap-driven", _aloha_mocap, "model.joint_prefix", "mocap bodies"),
]


def _verbs(tmp_path: Path) -> dict[str, list]:
    """Each verb's command line on robot.toml (motion.toml for the motion verbs)."""
    return {
        "check": ["check", "motion.toml", "--json"],
        "plot": ["plot", "motion.toml", "-o", tmp_path / "out.png"],
        "run": ["run", "motion.toml", "--json", "--log", tmp_path / "run.csv",
                "--no-plot"],
        "run-dynamixel": ["run", "motion.toml", "--backend", "dynamixel", "--no-plot",
                          "--log", tmp_path / "dxl.csv"],
        "live": ["live", "robot.toml", "--socket", tmp_path / "live.sock", "--log",
                 tmp_path / "live.csv", "--json"],
        "teach": ["teach", "robot.toml", "-o", tmp_path / "taught.toml", "--clock",
                  "realtime"],
        "emulate": ["emulate", "--robot", "robot.toml"],
    }


@pytest.mark.parametrize("case, make, key, words", CASES, ids=[c[0] for c in CASES])
def test_every_verb_refuses_a_model_that_cannot_carry_the_robot(sandbox, tmp_path, case,
                                                                make, key, words):
    doc = make(tmp_path)
    (tmp_path / "robot.toml").write_text(to_toml(doc))
    n = len(doc["joints"])
    motion = motion_doc()
    for k in motion["keyframes"]:
        k["positions"] = k["positions"][:n]
    (tmp_path / "motion.toml").write_text(to_toml(motion))
    written = [tmp_path / f for f in ("out.png", "run.csv", "dxl.csv", "live.csv",
                                      "taught.toml", "live.sock")]
    lines = {}
    for verb, argv in _verbs(tmp_path).items():
        answer = sandbox.cli(argv, tmp_path, timeout=20)
        assert_bad_input(argv, answer, needles=["robot.toml", key, words],
                         files_written=written)
        lines[verb] = [ln for ln in answer["stderr"].splitlines() if ln][-1]
    # one door: every verb says the same line
    assert len(set(lines.values())) == 1, lines


def test_a_robot_without_a_model_reads_none(tmp_path):
    """The door costs a robot without [model] nothing: load_robot and the whole check of
    its motion never import MuJoCo."""
    (tmp_path / "robot.toml").write_text(to_toml(mutate(robot_doc(), ("model",), DROP)))
    (tmp_path / "motion.toml").write_text(to_toml(motion_doc()))
    code = ("import sys\n"
            "from trajgen.cli import main\n"
            "assert main(['check', 'motion.toml']) == 0\n"
            "assert 'mujoco' not in sys.modules, 'MuJoCo imported'\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr

