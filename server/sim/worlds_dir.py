"""A folder of world files that a run may name by file name (``--worlds-dir`` of ``hsoc daemon``,
``hsoc server sim`` and ``hsoc up``).

A run request names a world; without a worlds folder only the shipped worlds (``table1``, ...)
may be named, because a request comes from the network (the dashboard, any zenoh client) and must
never name an arbitrary path on the machine. With one, a request may also name a file directly
inside it by its bare file name -- ``world_0.world.gz``, ``lab.yaml``, ``room.toml`` -- and
nothing else: no folder, no ``..``, no hidden file, no link leading out of it::

    wd = WorldsDir("/data/worlds")          # ValueError: not a folder
    wd.names()                              # ['lab.map', 'room.yaml', 'world_0.world.gz']
    wd.resolve("world_0.world.gz")          # /data/worlds/world_0.world.gz
    wd.resolve("../etc/passwd")             # ValueError saying why

A world file is one the simulator loads by its ending (a TOML world, Gazebo ``.world``/``.sdf``
plain or ``.gz``, map_server ``.yaml``/``.yml``, ARIA ``.map``); a task sidecar
(``<stem>.task.toml``) is not listed, it is read with its map. The simulator loads the file from
this path itself (``SIM_LOAD_WORLD``), so the folder must be readable on the simulator's machine
at the same path: the same machine (``hsoc up``) or a shared file system. The simulator server
holds to the same rule with its own ``--worlds-dir`` (``server/simbackend.py``): a
``SIM_LOAD_WORLD`` may name a shipped world or a file of that folder, nothing else.
"""

from __future__ import annotations

import os
from pathlib import Path

from hsoc.protocol import keys

from .mapworld import MAP_FORMATS
from .task import SIDECAR_SUFFIX

#: Endings (lower case) of the files the simulator loads as worlds.
WORLD_SUFFIXES = (".toml", *(suffix for suffix, _ in MAP_FORMATS))
#: An error names at most this many of the folder's worlds (a BARN folder holds 300).
NAMES_IN_ERRORS = 12


def is_world_file_name(name: str) -> bool:
    """Whether ``name`` ends as a world file does (a task sidecar does not count)."""
    low = name.lower()
    return low.endswith(WORLD_SUFFIXES) and not low.endswith(SIDECAR_SUFFIX)


class WorldsDir:
    """The world files directly inside one folder, named by their file names."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        p = Path(path).expanduser()
        if not p.is_dir():
            raise ValueError(f"--worlds-dir {os.fspath(path)}: not a folder")
        self.path = p.resolve()

    def names(self) -> list[str]:
        """The world files a request may name, sorted: regular files (or links to files in the
        folder) with a world ending and a name usable in a request (1-64 of letters, digits,
        ``_ - .``; others are left out)."""
        out = []
        try:
            entries = list(os.scandir(self.path))
        except OSError:
            return []
        for e in entries:
            if e.name.startswith(".") or not is_world_file_name(e.name):
                continue
            try:
                keys.check_id(e.name, "world")
            except ValueError:
                continue
            if self._inside(self.path / e.name):
                out.append(e.name)
        return sorted(out)

    def _inside(self, p: Path) -> bool:
        """``p`` is a file and, links followed, still directly inside the folder."""
        try:
            real = p.resolve(strict=True)
        except (OSError, RuntimeError):
            return False
        return real.parent == self.path and real.is_file()

    def resolve(self, name: str) -> Path:
        """The path of the world file ``name``; ValueError saying why if it is not one."""
        if (
            not name
            or name in (".", "..")
            or name.startswith(".")
            or any(c in name for c in ("/", "\\", "\x00"))
        ):
            raise ValueError(
                f"{name!r} is not a file name in the worlds folder "
                "(no folders, no '..', no hidden files)"
            )
        if not is_world_file_name(name):
            endings = ", ".join(s for s in WORLD_SUFFIXES)
            raise ValueError(
                f"{name!r} is not a world file (endings: {endings}; not {SIDECAR_SUFFIX})"
            )
        p = self.path / name
        if not self._inside(p):
            there = self.names()
            shown = ", ".join(there[:NAMES_IN_ERRORS]) + (
                ", ..." if len(there) > NAMES_IN_ERRORS else ""
            )
            raise ValueError(
                f"no world file {name!r} in the worlds folder (there: {shown or 'none'})"
            )
        return p
