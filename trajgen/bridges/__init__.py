"""Bridges to the formats other tools read and write: ROS 2 bags and messages
(:mod:`trajgen.bridges.ros2`, with rosbags), Rerun recordings (:mod:`trajgen.bridges.rerun`,
with rerun-sdk) and LeRobot datasets (:mod:`trajgen.bridges.lerobot`, with pyarrow).

Each library is optional, installed with an extra (``pip install 'trajgen[ros2]'``,
``[rerun]``, ``[lerobot]``, or ``[bridges]`` for all three): :func:`optional_import` is the
one door through which a bridge imports its library, so a missing one is bad input
(exit 2) naming the extra to install, found before any backend opens.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from trajgen.errors import InputError

#: the extra that installs each optional module, and the package it comes from
EXTRAS = {"rosbags": ("ros2", "rosbags"), "ruamel.yaml": ("ros2", "rosbags"),
          "rerun": ("rerun", "rerun-sdk"), "rerun_bindings": ("rerun", "rerun-sdk"),
          "pyarrow": ("lerobot", "pyarrow")}


def _missing(module: str, key: str) -> InputError:
    extra, package = EXTRAS.get(module.split(".")[0] if module not in EXTRAS
                                else module, ("bridges", module))
    return InputError(f"needs {package}, which is not installed", key=key,
                      expected=f"pip install 'trajgen[{extra}]'")


def optional_import(module: str, *, key: str) -> ModuleType:
    """``module`` imported, or an InputError at ``key`` (the flag or file that needs it)
    naming the extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise _missing(module, key) from None


def require(module: str, *, key: str) -> None:
    """That ``module`` is installed, found without importing it (rerun-sdk's import
    takes half a second, paid later or in another process): else the InputError of
    :func:`optional_import`."""
    import importlib.util

    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise _missing(module, key)
