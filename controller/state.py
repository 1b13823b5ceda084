"""Learned state never lost: one file per controller state, written atomically, checked on load.

A learning controller's whole state -- its hyper-parameters, its networks' prototypes, weights
and counters, the controller's name and a format version -- goes to ONE file (CONTROLLER.md,
"What the controller must be, as code"): the robot's experience must survive a crash, and a
damaged or foreign file must be refused, never half-read and never overwritten by the failed
load. The format is a numpy ``.npz`` archive (a zip of raw ``.npy`` arrays, no pickles) with one
extra member, ``__header__``, a UTF-8 JSON document::

    {"format": "hsoc-controller-state", "version": 8, "controller": "CM",
     "params": {...}, "counters": {...},
     "arrays": {"od_prototypes": {"dtype": "<f8", "shape": [12, 50]}, ...},
     "sha256": "..."}

``sha256`` covers the header without itself and every array's name, dtype, shape and bytes, so
a flipped bit anywhere is caught. Writing (:func:`save_state`):

1. serialise the archive in memory;
2. write it to a temporary file in the target's directory, flush and ``fsync`` it;
3. ``os.replace`` it over the target (atomic on POSIX), then ``fsync`` the directory so the
   rename itself survives a power cut.

A failure at any step removes the temporary file and raises :class:`StateError`; the target is
then either the old file or absent, never partial. Typical use::

    cm.save("robot1.state")                        # CoordinationModule.save
    cm = CoordinationModule.load("robot1.state")   # StateError if unusable
    ctl = load_controller("robot1.state")          # whichever learning controller it holds
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import tempfile
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .cm import CoordinationModule

#: The format tag and the version this build writes. Version 2 added the CM parameters
#: ``oa_hold`` and ``monotony_extinction``, version 3 ``near_miss`` and the counter
#: ``near_misses``, version 4 ``od_mirror``, ``tie_break`` and ``contact_reflex``, version 5
#: ``behind_yield`` and ``behind_yield_cycles``, version 6 ``turn_guard_cycles`` and
#: ``turn_guard_gap``, version 7 ``oa_arc_sides``, version 8 ``oa_memory``, version 9
#: ``oa_reflex``, version 10 ``oa_arc_short``, version 11 ``oa_reversal``, version 12
#: ``seek``, ``limiter``, ``switch_distance`` and ``switch_span``. Older files are still read, with
#: the values that make them act
#: as they did when they were saved (``oa_hold = 0``, ``monotony_extinction = "match"``,
#: ``near_miss = 0``, ``od_mirror = False``, ``tie_break = "mean"``, ``contact_reflex =
#: False``, ``behind_yield = 180``, ``behind_yield_cycles = 0``, ``turn_guard_cycles = 0``,
#: ``oa_arc_sides = False``, ``oa_memory = 0``, ``oa_reflex = 0``, ``oa_arc_short = 90``,
#: ``oa_reversal = False``, ``seek = "target"``, ``limiter = False``), see :data:`MIGRATIONS`.
FORMAT = "hsoc-controller-state"
#: Version 13 records a CM as its own parameters and its parts (``parts`` and every
#: ``"part.param"``, ``controller.parts``) instead of format 12's flat parameters, which
#: ``controller.cm_flat`` turns into parts on load.
VERSION = 13
#: The last version whose CM files hold flat parameters.
FLAT_VERSION = 12
#: What a version-N file lacks of each later version: the values that make it act as saved.
#: TS on the bearing, no cap (the switch's distances are moot with another output neuron)
_SINCE_12: dict[str, Any] = {
    "seek": "target",
    "limiter": False,
    "switch_distance": 0.45,
    "switch_span": 0.5,
}
#: OA leaves a short side by the arc alone
_SINCE_11: dict[str, Any] = {**_SINCE_12, "oa_reversal": False}
#: OA's arc test as versions 7-9 had it
_SINCE_10: dict[str, Any] = {**_SINCE_11, "oa_arc_short": 90.0}
#: the output neuron decides even where OD is silent
_SINCE_9: dict[str, Any] = {**_SINCE_10, "oa_reflex": 0.0}
_SINCE_8: dict[str, Any] = {**_SINCE_9, "oa_memory": 0}  # OA reads this cycle's scan alone
_SINCE_7: dict[str, Any] = {**_SINCE_8, "oa_arc_sides": False}  # OA's sides by the disk alone
_SINCE_6: dict[str, Any] = {**_SINCE_7, "turn_guard_cycles": 0, "turn_guard_gap": 5.0}
_SINCE_5: dict[str, Any] = {**_SINCE_6, "behind_yield": 180.0, "behind_yield_cycles": 0}
_SINCE_4: dict[str, Any] = {
    **_SINCE_5,
    "od_mirror": False,
    "tie_break": "mean",
    "contact_reflex": False,
}
_SINCE_3: dict[str, Any] = {**_SINCE_4, "near_miss": 0.0}
_SINCE_2: dict[str, Any] = {**_SINCE_3, "oa_hold": 0, "monotony_extinction": "match"}
#: Versions this build reads, and what an older file's parameters lack: the value that makes
#: the loaded module act exactly as it did when it was saved.
MIGRATIONS: dict[int, dict[str, Any]] = {
    1: _SINCE_2,
    2: _SINCE_3,
    3: _SINCE_4,
    4: _SINCE_5,
    5: _SINCE_6,
    6: _SINCE_7,
    7: _SINCE_8,
    8: _SINCE_9,
    9: _SINCE_10,
    10: _SINCE_11,
    11: _SINCE_12,
    12: {},
    13: {},
}
#: Counters every version has; and those a version added (an older file starts them at 0).
COUNTERS = ("collisions", "captures", "monotonies", "contacts", "decisions")
NEW_COUNTERS: dict[str, int] = {"near_misses": 3}
#: The archive member holding the JSON header.
HEADER = "__header__"
#: What a header's params and counters may hold: JSON scalars only.
_SCALARS = (bool, int, float, str)
#: What a damaged or foreign archive raises while it is read (a bad deflate stream is a
#: zlib.error, an unknown compression NotImplementedError, an encrypted member RuntimeError).
_UNREADABLE = (
    zipfile.BadZipFile,
    zlib.error,
    NotImplementedError,
    RuntimeError,
    ValueError,
    OSError,
    EOFError,
    KeyError,
)
#: Bounds checked before anything is allocated: the file's size, its members' total unpacked
#: size (a CM's state is a few hundred kB), the number of members and the header's size.
MAX_FILE_BYTES = 64 * 1024 * 1024
MAX_UNPACKED_BYTES = 256 * 1024 * 1024
MAX_MEMBERS = 256
MAX_HEADER_BYTES = 1024 * 1024


class StateError(Exception):
    """A state file cannot be written, or is missing, corrupt, truncated or incompatible.

    The message names the file and the reason, e.g.
    ``robot1.state: checksum mismatch (the file is corrupt)``.
    """


@dataclass(frozen=True)
class StateRecord:
    """What a state file holds, checked: the controller's name, its parameters, its counters
    and its named arrays (read-only copies)."""

    controller: str
    params: dict[str, Any]
    counters: dict[str, int]
    arrays: dict[str, np.ndarray]
    version: int = VERSION


# ---------------------------------------------------------------- checksum


def _digest(header: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> str:
    """sha256 over the header (canonical JSON, without ``sha256``) and every array."""
    h = hashlib.sha256()
    body = {k: v for k, v in header.items() if k != "sha256"}
    h.update(json.dumps(body, sort_keys=True, separators=(",", ":")).encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


# ---------------------------------------------------------------- writing


def save_state(
    path: str | os.PathLike[str],
    controller: str,
    params: Mapping[str, Any],
    arrays: Mapping[str, np.ndarray],
    counters: Mapping[str, int],
) -> None:
    """Write one state file at ``path`` atomically (steps 1-3 of the module docstring)."""
    target = os.fspath(path)
    for where, values in (("params", params), ("counters", counters)):
        for k, v in values.items():
            if not isinstance(v, _SCALARS):
                raise StateError(f"{target}: {where}.{k} is not a JSON scalar: {v!r}")
    clean = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    if HEADER in clean:
        raise StateError(f"{target}: {HEADER!r} is a reserved array name")
    header: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "controller": controller,
        "params": dict(params),
        "counters": {k: int(v) for k, v in counters.items()},
        "arrays": {k: {"dtype": a.dtype.str, "shape": list(a.shape)} for k, a in clean.items()},
    }
    header["sha256"] = _digest(header, clean)
    buf = io.BytesIO()
    members: dict[str, Any] = dict(clean)
    members[HEADER] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    np.savez(buf, **members)
    _atomic_write(target, buf.getvalue())


def _atomic_write(target: str, data: bytes) -> None:
    directory = os.path.dirname(os.path.abspath(target))
    base = os.path.basename(target)
    tmp: str | None = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{base}.", suffix=".tmp", dir=directory)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
        tmp = None
        _fsync_dir(directory)
    except OSError as e:
        raise StateError(f"{target}: cannot write the state: {e.strerror or e}") from e
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def _fsync_dir(directory: str) -> None:
    """Make a rename in ``directory`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# ---------------------------------------------------------------- reading


def load_state(path: str | os.PathLike[str]) -> StateRecord:
    """Read and check a state file; StateError naming the file and the reason otherwise.

    Never writes: a refused file is left exactly as it was.
    """
    target = os.fspath(path)
    try:
        with open(target, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_FILE_BYTES:
                raise StateError(
                    f"{target}: {size} bytes, more than a state file may hold "
                    f"({MAX_FILE_BYTES}); not read"
                )
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise StateError(f"{target}: cannot read: {e.strerror or e}") from e
    if len(data) > MAX_FILE_BYTES:  # it grew while we looked
        raise StateError(f"{target}: more than {MAX_FILE_BYTES} bytes; not read")
    _check_members(target, data)
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            names = list(npz.files)
            if HEADER not in names:
                raise StateError(f"{target}: not a controller state (no {HEADER})")
            raw = {n: np.array(npz[n]) for n in names}
    except StateError:
        raise
    except (*_UNREADABLE, MemoryError) as e:
        raise StateError(f"{target}: not a readable state file (corrupt or truncated: {e})") from e
    try:
        header = json.loads(raw.pop(HEADER).tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise StateError(f"{target}: the header is not valid JSON ({e})") from e
    except RecursionError:
        raise StateError(f"{target}: the header nests too deeply to be a state's") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise StateError(f"{target}: not an {FORMAT} file")
    version = header.get("version")
    if type(version) is not int or version not in MIGRATIONS:
        readable = ", ".join(str(v) for v in sorted(MIGRATIONS))
        raise StateError(f"{target}: format version {version!r}; this build reads {readable}")
    for key, kind in (
        ("controller", str),
        ("params", dict),
        ("counters", dict),
        ("arrays", dict),
        ("sha256", str),
    ):
        if not isinstance(header.get(key), kind):
            raise StateError(f"{target}: header field {key!r} missing or not a {kind.__name__}")
    declared = header["arrays"]
    if set(declared) != set(raw):
        raise StateError(
            f"{target}: the arrays do not match the header "
            f"(declared {sorted(declared)}, found {sorted(raw)})"
        )
    for name, a in raw.items():
        spec = declared[name]
        if (
            not isinstance(spec, dict)
            or spec.get("dtype") != a.dtype.str
            or (spec.get("shape") != list(a.shape))
        ):
            raise StateError(f"{target}: array {name!r} differs from its header entry")
    if _digest(header, raw) != header["sha256"]:
        raise StateError(f"{target}: checksum mismatch (the file is corrupt)")
    for a in raw.values():
        a.setflags(write=False)
    return StateRecord(
        controller=header["controller"],
        params=dict(header["params"]),
        counters={k: int(v) for k, v in header["counters"].items()},
        arrays=raw,
        version=version,
    )


def _check_members(target: str, data: bytes) -> None:
    """Refuse an archive whose members would take more memory than a state can need, from
    the zip directory and each ``.npy`` header alone (a shape declared at 800 GB, a zip bomb),
    before numpy allocates anything."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            infos = z.infolist()
            if len(infos) > MAX_MEMBERS:
                raise StateError(f"{target}: {len(infos)} members, more than {MAX_MEMBERS}")
            unpacked = sum(i.file_size for i in infos)
            if unpacked > MAX_UNPACKED_BYTES:
                raise StateError(
                    f"{target}: its members unpack to {unpacked} bytes, more than a state may "
                    f"hold ({MAX_UNPACKED_BYTES})"
                )
            for info in infos:
                name = info.filename.removesuffix(".npy")
                if name == HEADER and info.file_size > MAX_HEADER_BYTES:
                    raise StateError(f"{target}: a header of {info.file_size} bytes")
                with z.open(info) as f:
                    version = np.lib.format.read_magic(f)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(f)
                    elif version == (2, 0):
                        shape, _, dtype = np.lib.format.read_array_header_2_0(f)
                    else:
                        raise StateError(f"{target}: array {name!r}: .npy version {version}")
                need = math.prod(int(n) for n in shape) * int(dtype.itemsize)
                if dtype.hasobject or need > info.file_size:
                    raise StateError(
                        f"{target}: array {name!r} declares {need} bytes of {dtype} in a "
                        f"member of {info.file_size}"
                    )
    except StateError:
        raise
    except _UNREADABLE as e:
        raise StateError(f"{target}: not a readable state file (corrupt or truncated: {e})") from e


# ---------------------------------------------------------------- controllers


def save_controller(ctl: CoordinationModule, path: str | os.PathLike[str]) -> None:
    """Save a coordination module's whole state (parameters, networks, counters)."""
    arrays: dict[str, np.ndarray] = {}
    for key, net in (("od", ctl.od), ("ta", ctl.ta), ("td", ctl.td)):
        prototypes, weights, wins = net.state()
        arrays[f"{key}_prototypes"] = prototypes
        arrays[f"{key}_weights"] = weights
        arrays[f"{key}_wins"] = wins
    counters = {k: getattr(ctl, k) for k in (*COUNTERS, *NEW_COUNTERS)}
    save_state(path, ctl.name, ctl.params(), arrays, counters)


def load_controller(path: str | os.PathLike[str]) -> CoordinationModule:
    """The controller a state file holds, restored bit-exactly; StateError if unusable.

    A "CM" file (``CoordinationModule``) or a "CM-paper" one (``controller.cm_paper.PaperCM``,
    since version 11: its own parameters, no migrations). The file's parameter names must be
    exactly this build's (same schema): a state saved by a build with other parameters is
    refused rather than guessed at.
    """
    from .cm import OWN_PARAMS, CoordinationModule
    from .cm_flat import FLAT_NAMES
    from .cm_paper import PAPER_PARAM_NAMES, PAPER_SINCE, PaperCM

    target = os.fspath(path)
    rec = load_state(target)
    cls: type[CoordinationModule]
    names: tuple[str, ...]
    migration: Mapping[str, Any]
    if rec.controller == CoordinationModule.name:
        cls, names, migration = CoordinationModule, FLAT_NAMES, MIGRATIONS[rec.version]
    elif rec.controller == PaperCM.name:
        if rec.version < PAPER_SINCE:
            raise StateError(
                f"{target}: a version-{rec.version} file cannot hold a {PaperCM.name!r} state "
                f"(there since version {PAPER_SINCE})"
            )
        cls, names, migration = PaperCM, PAPER_PARAM_NAMES, {}
    else:
        raise StateError(
            f"{target}: holds a {rec.controller!r} state; only 'CM' and 'CM-paper' are loadable"
        )
    params = dict(rec.params)
    for k, v in migration.items():
        if k in params:  # an old file cannot know a newer parameter
            raise StateError(f"{target}: version {rec.version} file with parameter {k!r}")
        params[k] = v
    flat = cls is CoordinationModule and rec.version <= FLAT_VERSION
    if cls is CoordinationModule and not flat:  # its own parameters, parts, "part.param"
        names = (*OWN_PARAMS, "parts", *(k for k in params if "." in k))
    missing = sorted(set(names) - set(params))
    unknown = sorted(set(params) - set(names))
    if missing or unknown:
        raise StateError(
            f"{target}: incompatible parameters (missing {missing}, unknown {unknown})"
        )
    try:
        ctl = CoordinationModule.from_flat(**params) if flat else cls(**params)
    except (TypeError, ValueError, OverflowError) as e:
        raise StateError(f"{target}: invalid parameters: {e}") from e
    if not flat and ctl.params() != params:  # a part's setting missing, or one too many
        built = ctl.params()
        missing = sorted(set(built) - set(params))
        differ = sorted(k for k in set(built) & set(params) if built[k] != params[k])
        raise StateError(
            f"{target}: incompatible parameters (missing {missing}, differing {differ})"
        )
    expected = {f"{k}_{p}" for k in ("od", "ta", "td") for p in ("prototypes", "weights", "wins")}
    if set(rec.arrays) != expected:
        raise StateError(f"{target}: arrays {sorted(rec.arrays)}, expected {sorted(expected)}")
    try:
        for key, net in (("od", ctl.od), ("ta", ctl.ta), ("td", ctl.td)):
            net.load(
                rec.arrays[f"{key}_prototypes"].astype(np.float64, copy=False),
                rec.arrays[f"{key}_weights"].astype(np.float64, copy=False),
                rec.arrays[f"{key}_wins"].astype(np.int64, copy=False),
            )
    except ValueError as e:
        raise StateError(f"{target}: {e}") from e
    counters = rec.counters
    for k in (*COUNTERS, *NEW_COUNTERS):
        if k in counters:
            setattr(ctl, k, counters[k])
        elif rec.version >= NEW_COUNTERS.get(k, 0):
            raise StateError(f"{target}: counter {k!r} missing")
    return ctl
