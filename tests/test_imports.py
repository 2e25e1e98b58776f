"""The import rules, read from the source with ``ast`` (nothing is imported to check them).

1. ``sim/`` is the Dynamixel backend's independent oracle: it imports nothing of trajgen but
   ``trajgen.errors``, so no bug in trajgen's code can be the same on both sides.
2. ``trajgen/`` and ``sim/`` together have no import cycle: no module imports one that
   imports it back, directly or through others.

Every import counts: at the top, inside functions, under ``if TYPE_CHECKING``, absolute and
relative, and a package ``__init__``'s re-exports (``from .bus import Chain`` is an edge
``sim.dynamixel -> sim.dynamixel.bus``).  ``from a.b import c`` is an edge to the module
``a.b.c`` when there is one, else to ``a.b``.  The packages a dotted import passes through
(``import a.b.c`` also runs ``a/__init__``) are not edges: every module of a package would
otherwise be in a cycle with an ``__init__`` that re-exports it.  Imports made by name at
run time (``importlib.import_module``, entry points) are not statements and not seen.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("trajgen", "sim")
#: all of trajgen that sim/ may import
SIM_MAY_IMPORT = {"trajgen.errors"}


def _modules() -> dict[str, Path]:
    """Dotted name -> file, for every module of the packages."""
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Modules that module ``name`` (file ``path``) imports: every module its import
    statements name, wherever they are; for ``from X import y``, ``X.y`` if it is a module
    of ``known``, else ``X``."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                if node.level > 1:
                    base = base[: len(base) - (node.level - 1)]
                assert base, f"{path}:{node.lineno}: relative import above the top package"
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module
            for alias in node.names:
                full = f"{source}.{alias.name}"
                out.add(full if full in known else source)
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    known = set(modules)
    return {name: _imports(name, path, known) for name, path in modules.items()}


def _ours(target: str) -> bool:
    return target.split(".")[0] in PACKAGES


def test_sim_imports_nothing_of_trajgen_but_its_errors():
    offences = []
    for name, targets in sorted(_graph().items()):
        if name.split(".")[0] != "sim":
            continue
        for target in sorted(targets):
            if target.split(".")[0] == "trajgen" and target not in SIM_MAY_IMPORT:
                offences.append(f"{name} imports {target}")
    assert not offences, "sim/ may import only trajgen.errors of trajgen:\n" + "\n".join(offences)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with a cycle (Tarjan), each sorted, in order."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in graph:
                continue                       # outside our packages
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph[v]:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def _a_cycle(graph: dict[str, set[str]], component: list[str]) -> list[str]:
    """One concrete cycle through the component's first module, for the message."""
    members, start = set(component), component[0]
    paths = {start: [start]}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & members):
                if w == start:
                    return paths[v] + [start]
                if w not in paths:
                    paths[w] = paths[v] + [w]
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"no cycle through {start}")


def test_no_import_cycles_in_trajgen_and_sim():
    graph = _graph()
    cycles = _cycles(graph)
    lines = [" -> ".join(_a_cycle(graph, c)) + f"   (component: {', '.join(c)})"
             for c in cycles]
    assert not cycles, "import cycles:\n" + "\n".join(lines)


def test_the_graph_sees_every_kind_of_import(tmp_path):
    # the reader itself: relative, nested, function-local and __init__ re-exports
    source = tmp_path / "mod.py"
    source.write_text("import trajgen\nfrom trajgen import errors, robot as r, __version__\n"
                      "def f():\n    from .. import bus\n    from ..x.y import z\n"
                      "    if True:\n        import sim.dynamixel.faults\n")
    known = {"trajgen.errors", "trajgen.robot", "sim.dynamixel.bus"}
    assert _imports("sim.dynamixel.sub.mod", source, known) == {
        "trajgen", "trajgen.errors", "trajgen.robot", "sim.dynamixel.bus",
        "sim.dynamixel.x.y", "sim.dynamixel.faults"}
    graph = _graph()
    assert "sim.dynamixel.bus" in graph["sim.dynamixel"]                 # __init__ re-export
    assert "sim.dynamixel.mujoco_shafts" in graph["sim.dynamixel"]       # inside __getattr__
    assert "sim.dynamixel.protocol" in graph["sim.dynamixel.bus"]        # from . import protocol
    assert "sim.dynamixel" in graph["trajgen.commands.emulate"]          # trajgen may use sim
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"d"}, "e": {"a"}}) == \
        [["a", "b", "c"], ["d"]]


def test_sim_loads_no_trajgen_backend_or_command():
    # at run time ``trajgen.errors`` brings trajgen's package __init__ with it (and with
    # trajgen.live the backend protocol, trajgen.backends.base); what must never come is a
    # backend of trajgen's (its Dynamixel or MuJoCo code) or the commands that build on it
    code = ("import sys, sim.dynamixel, sim.dynamixel.__main__, sim.dynamixel.mujoco_shafts\n"
            "print(' '.join(sorted(m for m in sys.modules if m.startswith('trajgen'))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120, check=True).stdout.split()
    assert "trajgen.errors" in out
    loaded = [m for m in out if m.startswith(("trajgen.backends.dynamixel",
                                              "trajgen.backends.mujoco", "trajgen.commands",
                                              "trajgen.cli"))]
    assert not loaded, loaded


#: trajgen's numeric core: the math, the representation, the check, repairs and timing
CORE = ("trajgen.kernels", "trajgen.piecewise", "trajgen.splines", "trajgen.check",
        "trajgen.repair", "trajgen.timing", "trajgen.retiming", "trajgen.keyframes",
        "trajgen.bounds", "trajgen.validate", "trajgen.scurve", "trajgen.jerk_timing")
#: Where the core may import Ruckig (issue 21): the jerk-limited timing through waypoints
#: plans each segment on it; nowhere else in the core.
MAY_IMPORT_RUCKIG = {"trajgen.jerk_timing"}


def _runtime_imports(path: Path) -> set[str]:
    """Top-level module names a file imports when it runs: ``if TYPE_CHECKING`` blocks
    (annotations only) left out."""
    tree = ast.parse(path.read_text(), str(path))
    skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
            and getattr(node.test, "id", None) == "TYPE_CHECKING"
            for n in ast.walk(node)}
    out = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and not node.level:
            out.add(node.module)
    return out


def test_the_numeric_core_imports_only_numpy_and_trajgen_errors():
    allowed = set(CORE) | {"trajgen.errors", "numpy", "numpy.typing", "__future__"}
    stdlib = set(sys.stdlib_module_names)
    modules = _modules()
    offences = []
    for name in CORE:
        also = {"ruckig"} if name in MAY_IMPORT_RUCKIG else set()
        for target in sorted(_runtime_imports(modules[name])):
            if target not in allowed | also and target.split(".")[0] not in stdlib:
                offences.append(f"{name} imports {target}")
    assert not offences, "\n".join(offences)


def test_only_the_online_planner_and_the_jerk_limited_timing_import_ruckig():
    # issue 21: the numeric core's "numpy only" gives way there and nowhere else
    modules = _modules()
    users = sorted(name for name, path in modules.items()
                   if any(t.split(".")[0] == "ruckig" for t in _runtime_imports(path)))
    assert set(users) <= MAY_IMPORT_RUCKIG | {"trajgen.online"}, users
    assert "trajgen.online" in users


def test_importing_trajgen_and_its_cli_loads_nothing_numeric():
    # the console entry installs its signal handlers before numpy loads (trajgen.signals):
    # the package's names load on first use (PEP 562), a verb when a command line names it
    code = ("import sys, trajgen, trajgen.cli\n"
            "heavy = [m for m in ('numpy', 'mujoco', 'matplotlib', 'trajgen.check')"
            " if m in sys.modules]\n"
            "print(' '.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120, check=True).stdout.split()
    assert out == [], out


def test_the_public_names_work_as_if_imported_eagerly():
    code = """
import trajgen
import trajgen.live                      # the submodule first: trajgen.live stays the function
from trajgen.live_stream import live
assert trajgen.live is live and callable(trajgen.live)
names = set(trajgen.__all__) | {"Arm", "ArmState", "LiveStreamer", "StreamFault", "live"}
assert names <= set(dir(trajgen)), names - set(dir(trajgen))
from trajgen import hermite, OvershootReport, CheckReport, plan_times, TrajgenError
assert OvershootReport is CheckReport and issubclass(TrajgenError, Exception)
traj = trajgen.hermite([0.0, 1.0], [[0.0], [1.0]], [[0.0], [0.0]])
assert abs(float(traj(0.5)[0]) - 0.5) < 1e-12
for name in names:
    assert getattr(trajgen, name) is not None, name
from trajgen.live import LiveTrajectory
assert trajgen.LiveTrajectory is LiveTrajectory
assert trajgen.motion.load_motion is not None          # a submodule by attribute
try:
    trajgen.no_such_name
except AttributeError:
    pass
else:
    raise AssertionError("an unknown name resolved")
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert out.stdout.strip() == "ok", out.stderr


#: what `trajgen --version` / `--help` must not load: the numeric stack and every verb
HEAVY = ("numpy", "mujoco", "matplotlib", "rich", "scipy", "trajgen.commands.arguments")


@pytest.mark.parametrize("flag", ["--version", "--help", "-h"])
def test_version_and_help_import_no_numpy_nor_any_verb(flag):
    # the real entry (python -m trajgen) in a fresh process; -X importtime names every
    # module the process imported, on stderr
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "trajgen", flag],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    imported = {line.rsplit("|", 1)[1].strip() for line in proc.stderr.splitlines()
                if line.startswith("import time:") and "|" in line}
    assert "trajgen.cli" in imported, sorted(imported)
    loaded = sorted(m for m in imported
                    if m in HEAVY or m.startswith("trajgen.commands."))
    assert loaded == [], loaded
    if flag == "--version":
        assert proc.stdout == f"trajgen {_version()}\n"
    else:                                # every verb listed, with its one line of help
        from trajgen.cli import COMMANDS

        for name, _, text in COMMANDS:
            assert name in proc.stdout and text.split()[0] in proc.stdout, name


def _version() -> str:
    text = (ROOT / "trajgen" / "__init__.py").read_text()
    return text.split('__version__ = "', 1)[1].split('"', 1)[0]


def test_a_command_line_imports_only_the_verb_it_names():
    code = ("import sys\nfrom trajgen.cli import main\n"
            "code = main(['bus-budget', '--servos', '6', '--baud', '1000000', '--json'])\n"
            "verbs = sorted(m for m in sys.modules if m.startswith('trajgen.commands.'))\n"
            "print(code, ' '.join(verbs), file=sys.stderr)")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    code, *verbs = proc.stderr.split()
    assert code == "0" and '"max_rate_hz"' in proc.stdout, proc.stderr
    assert verbs == ["trajgen.commands.bus_budget"], verbs


def test_the_full_parser_still_has_every_verb_and_its_options():
    # build_parser() without a verb (the docs' CLI reference, the fuzzers) adds them all
    import argparse

    from trajgen.cli import COMMANDS, build_parser

    sub = next(a for a in build_parser()._actions
               if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == [name for name, _, _ in COMMANDS]
    for name, parser in sub.choices.items():
        assert any(a.option_strings != ["-h", "--help"] for a in parser._actions), name
        assert parser.get_default("handler") is not None, name
