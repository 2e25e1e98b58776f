"""Adversarial corpus, generated: hypothesis mutates the valid motion file and robot
config (tests/adversarial/corpus.py) one change at a time (a value replaced by a random
TOML value of another type or an extreme number, a key dropped or added, the text cut
short, bytes flipped, random bytes) and feeds them to ``trajgen.motion.load_motion`` and
``trajgen.robot.load_robot``.

Whatever the document, the loader either returns or raises a ``TrajgenError`` (the
ConfigError / InputError family) whose message names the file; it shows no Python
warning and it returns within seconds.  Each call runs in a fork of a prepared process
(tests/adversarial/sandbox.py), with a memory and a time limit.
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent / "adversarial"))
from corpus import DROP, motion_doc, mutate, robot_doc, to_toml, untimed_doc  # noqa: E402

#: a loader answers within this (the slowest valid load here takes milliseconds)
FAST_S = 3.0
FUZZ = settings(max_examples=150, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A folder with the valid robot.toml the motions name."""
    path = tmp_path_factory.mktemp("adversarial-toml")
    (path / "robot.toml").write_text(to_toml(robot_doc()))
    return path


# ---------------------------------------------------------------------------- values
EXTREME_FLOATS = [float("nan"), float("inf"), float("-inf"), 1e308, -1e308, 1.7976931348623157e308,
                  5e-324, -0.0, 0.0, 1e-9, 1e7, 86400.0 * 2, 2.0 ** 53 + 1]
EXTREME_INTS = [0, -1, 1, 2 ** 31, 2 ** 53 + 1, 2 ** 63 - 1, 2 ** 63, -(2 ** 63), 2 ** 64,
                10 ** 30, 1_000_000_000, 253, 255, 4096, -4096]
scalars = st.one_of(
    st.sampled_from(EXTREME_FLOATS), st.sampled_from(EXTREME_INTS),
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-(2 ** 70), 2 ** 70),
    st.booleans(),
    st.text(st.characters(blacklist_categories=("Cs",)), max_size=12),
    st.sampled_from(["", "rad", "deg", "loop", "pingpong", "hermite", "monotone", "linear",
                     "c2", "natural", "robot.toml", "../robot.toml", "/dev/null", ".",
                     "XM430-W350", "AX-12A", "waist", "nan", "1e308", "\u202e", "\x00"]))
toml_values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=8),
    st.dictionaries(st.sampled_from(["waist", "elbow", "x", "time", "positions", "id", "ü"]),
                    inner, max_size=4)), max_leaves=12)


def _paths(node, prefix=()):
    """Every key path (keys and list indices) in a document."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) \
        if isinstance(node, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out += _paths(v, prefix + (k,))
    return out


def _tables(node, prefix=()):
    """Key paths of every table (dict) in a document, the top level included."""
    out = [prefix] if isinstance(node, dict) else []
    items = node.items() if isinstance(node, dict) else enumerate(node) \
        if isinstance(node, list) else ()
    for k, v in items:
        out += _tables(v, prefix + (k,))
    return out


@st.composite
def mutated(draw, doc):
    """(how, TOML text or bytes) of ``doc`` changed in one way."""
    how = draw(st.sampled_from(["replace", "replace", "replace", "drop", "add", "truncate",
                                "flip", "bytes"]))
    if how == "replace":
        path = draw(st.sampled_from(_paths(doc)))
        return f"{path} = ...", to_toml(mutate(doc, path, draw(toml_values)))
    if how == "drop":
        path = draw(st.sampled_from(_paths(doc)))
        if isinstance(path[-1], int):            # a list entry: drop it from its list
            new = mutate(doc, path, DROP) if False else _drop_entry(doc, path)
        else:
            new = mutate(doc, path, DROP)
        return f"drop {path}", to_toml(new)
    if how == "add":
        table = draw(st.sampled_from(_tables(doc)))
        key = draw(st.text(st.characters(blacklist_categories=("Cs",)), min_size=1,
                           max_size=8))
        return f"add {table + (key,)}", to_toml(mutate(doc, table + (key,), draw(toml_values)))
    text = to_toml(doc).encode()
    if how == "truncate":
        cut = draw(st.integers(0, len(text) - 1))
        return f"cut at {cut}", text[:cut]
    if how == "flip":
        at = draw(st.integers(0, len(text) - 1))
        byte = draw(st.integers(0, 255))
        return f"byte {at} = {byte}", text[:at] + bytes([byte]) + text[at + 1:]
    return "random bytes", draw(st.binary(max_size=300))


def _drop_entry(doc, path):
    import copy
    out = copy.deepcopy(doc)
    node = out
    for step in path[:-1]:
        node = node[step]
    del node[path[-1]]
    return out


def _check(sandbox, folder, func, name, how, data):
    work = Path(tempfile.mkdtemp(dir=folder))
    if func == "robot":
        target = work / name
    else:
        target = work / name
        (work / "robot.toml").write_text(to_toml(robot_doc()))
    if isinstance(data, bytes):
        target.write_bytes(data)
    else:
        target.write_text(data)
    answer = sandbox.load(func, target, timeout=FAST_S * 3)
    why = (f"\n  load_{func}({target.name}) after {how}\n  document: {data[:600]!r}"
           f"\n  answer: rc {answer.get('rc')}, exc {answer.get('exc')}, "
           f"warnings {answer.get('warnings')}, {answer['elapsed']:.2f} s"
           f"{' TIMED OUT' if answer['timed_out'] else ''}"
           f"{' killed by signal %s' % answer['signal'] if answer['signal'] else ''}"
           f"\n  stderr: {answer['stderr'][-800:]!r}")
    assert not answer["timed_out"] and answer["signal"] is None, "the load did not end" + why
    assert answer["elapsed"] < FAST_S, "the load is slow" + why
    exc = answer["exc"]
    assert exc is None or exc["trajgen"], f"raised {exc and exc['type']}, not a TrajgenError" + why
    if exc is not None:
        assert target.name in exc["message"], "the error does not name the file" + why
        assert "\n" not in exc["message"], "the error is not one line" + why
    assert not answer["warnings"], "Python warning" + why
    assert "Traceback" not in answer["stderr"], "traceback" + why


@FUZZ
@given(case=mutated(motion_doc()))
def test_load_motion_of_a_mutated_timed_motion(sandbox, folder, case):
    _check(sandbox, folder, "motion", "motion.toml", *case)


@FUZZ
@given(case=mutated(dict(motion_doc(), playback="pingpong", cycles=2)))
def test_load_motion_of_a_mutated_pingpong_motion(sandbox, folder, case):
    _check(sandbox, folder, "motion", "motion.toml", *case)


@FUZZ
@given(case=mutated(untimed_doc()))
def test_load_motion_of_a_mutated_untimed_motion(sandbox, folder, case):
    _check(sandbox, folder, "motion", "motion.toml", *case)


@settings(FUZZ, max_examples=200)
@given(case=mutated(robot_doc()))
def test_load_robot_of_a_mutated_config(sandbox, folder, case):
    _check(sandbox, folder, "robot", "robot.toml", *case)


@pytest.mark.parametrize("cycles", [10 ** 6, 10 ** 9, 2 ** 63])
def test_millions_of_pingpong_cycles_load_or_are_refused_fast(sandbox, folder, cycles):
    # the case, pinned (a random mutation rarely lands on it): unrolling 10^9
    # cycles must not be attempted; the loader answers within seconds either way
    doc = dict(motion_doc(), playback="pingpong", cycles=cycles)
    work = Path(tempfile.mkdtemp(dir=folder))
    (work / "robot.toml").write_text(to_toml(robot_doc()))
    (work / "motion.toml").write_text(to_toml(doc))
    answer = sandbox.load("motion", work / "motion.toml", timeout=10)
    assert not answer["timed_out"] and answer["elapsed"] < FAST_S, \
        f"load_motion with cycles = {cycles}: {answer['elapsed']:.1f} s, {answer['stderr'][-300:]!r}"
    exc = answer["exc"]
    assert exc is None or (exc["trajgen"] and "motion.toml" in exc["message"]), exc
