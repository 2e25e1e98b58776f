"""``--link PATH`` (``--link NAME=PATH`` per bus): a fixed name for an emulated chain's pty.

A pty's path (``/dev/pts/N``) changes from one start to the next; a symlink at a path
the user chose does not, so a workflow can be pasted as written.  The rules:

- the link's folder must exist; PATH must be new, or a symlink whose target is gone
  (a *dangling* link, left by an emulator that was killed), which is replaced;
- a symlink to the live pty it was made for (one allocated before the link: another
  emulator serves it), to any other existing file, and any other file are refused: bad
  input, exit 2, before a chain starts; a symlink to a pty allocated after it (its
  number reused since its emulator died: a pty's ctime is its allocation) is stale;
- the link is made (atomically: a temporary symlink renamed over PATH) once the chain's
  pty exists, and removed when the emulator stops, if it still points to that pty.

:func:`parse_links` checks the option values before anything starts; :func:`make_links`
and :func:`remove_links` bracket serving (:func:`sim.dynamixel.options.serve`).
"""

from __future__ import annotations

import os
from pathlib import Path

from trajgen.errors import InputError

FORM = "PATH, or NAME=PATH per bus of a robot on several buses"


def parse_links(texts: list[str], buses: list[str]) -> dict[str, Path]:
    """``--link`` values as {bus name: link path} for the chains ``buses`` (one chain: the
    name ""); InputError naming the value that cannot be a link (an unknown bus, a bare
    PATH on several buses, one bus or path twice, a missing folder, a path in use)."""
    several = len(buses) > 1
    out: dict[str, Path] = {}
    for text in texts:
        name, sep, rest = text.partition("=")
        if sep and (name in buses or (several and "/" not in name)):
            bus, path_text = name, rest
        elif several:
            raise InputError("a robot on several buses links each bus by name",
                             key="--link", value=text,
                             expected=f"NAME=PATH with NAME one of {buses}")
        else:
            bus, path_text = buses[0], text
        if bus not in buses:
            raise InputError("no bus of that name", key="--link", value=text,
                             expected=f"NAME=PATH with NAME one of {buses}")
        if not path_text:
            raise InputError("no path", key="--link", value=text, expected=FORM)
        if bus in out:
            raise InputError("a second link for the same bus", key="--link", value=text,
                             expected="one --link per bus")
        path = Path(path_text)
        if any(os.path.abspath(path) == os.path.abspath(p) for p in out.values()):
            raise InputError("the same path for two buses", key="--link", value=text,
                             expected="one path per bus")
        check_link_path(path, text)
        out[bus] = path
    return out


def check_link_path(path: Path, text: str) -> None:
    """InputError unless ``path`` can become the link: its folder exists and it is new or
    a dangling symlink."""
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError("the link's folder does not exist", key="--link", value=text,
                         expected=f"a path in an existing folder ({folder} is not one)")
    if not os.path.lexists(path):
        return
    if not path.is_symlink():
        kind = "a folder" if path.is_dir() else "a file that is not a symlink"
        raise InputError(f"the path is {kind}", key="--link", value=text,
                         expected="a new path, or a dangling link a killed emulator left")
    target = os.readlink(path)
    if not os.path.exists(path):
        return                           # dangling: its emulator is gone
    if not target.startswith("/dev/pts/"):
        raise InputError(f"the link points to an existing file: {target}", key="--link",
                         value=text, expected="a new path, or a dangling link a killed "
                         "emulator left")
    if os.stat(target).st_ctime_ns > os.lstat(path).st_ctime_ns:
        return                           # a pty allocated after the link: a reused number
    raise InputError(f"the link points to a live pty another emulator serves: {target}",
                     key="--link", value=text, expected="a new path, or a dangling link "
                     "(stop that emulator, or remove the link)")


def make_links(links: dict[str, Path], ptys: dict[str, str]) -> list[tuple[Path, str]]:
    """Point each link at its bus's pty (``ptys``: {bus name: pty path}); a dangling
    link at the path is replaced.  The (link, pty) pairs made, for :func:`remove_links`.
    InputError (the ones made removed again) when a path was taken meanwhile."""
    made: list[tuple[Path, str]] = []
    try:
        for bus, path in links.items():
            check_link_path(path, str(path))           # again: time passed since parsing
            temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            if os.path.lexists(temporary):
                os.unlink(temporary)
            os.symlink(ptys[bus], temporary)
            os.replace(temporary, path)
            made.append((path, ptys[bus]))
    except OSError as exc:
        remove_links(made)
        raise InputError(f"cannot make the link ({exc.strerror or exc})", key="--link",
                         value=str(path), expected="a writable folder") from None
    except BaseException:
        remove_links(made)
        raise
    return made


def remove_links(made: list[tuple[Path, str]]) -> None:
    """Remove each link that still points to its pty (one another emulator replaced it
    with its own is left alone)."""
    for path, pty in made:
        try:
            if os.readlink(path) == pty:
                os.unlink(path)
        except OSError:
            pass
