"""World corpora for ``hsoc bench navigate``: which worlds a run measures, and their declared split.

A corpus is named on the command line and resolved here into :class:`WorldSpec` entries, each
loadable in any process (a worker, a cluster node) and each labelled ``train`` or ``test`` *before*
anything runs::

    specs = resolve("barn", barn_dir="/data/barn")            # BARN's shipped test worlds
    specs = resolve("barn-train:25")                          # 25 train worlds, for a sweep
    specs = resolve("generated:barn:20")                      # seeds 10000..10019 (test)
    specs = resolve("generated:rooms:5:0")                    # seeds 0..4 (train)
    specs = resolve("my_maps/")                               # every world file in a folder
    world = specs[0].load()

The split (:data:`SPLIT`, recorded in every results file): settings are chosen only on train
worlds. BARN's standard test set is worlds 0, 6, 12, ..., 294 (the challenge's own); of those,
0-144 are shipped and 150-294 are held back outside this repository. Every other BARN world is
train. Generated worlds with a seed below :data:`GENERATED_TEST_SEED` are train, the others test.
A user's own folder of maps is test: nobody tuned on it.

BARN's protocol (the challenge's ``run.py``, ``../shared/barn/README.md``): start at (-2, 3)
heading +y, goal (-2, 13), success within 1 m of it with no collision in 100 s; the reference
path ``path_N.npy`` gives the optimal time.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hsoc.server.sim import World

#: BARN's start (x, y, heading in degrees), goal and success radius, in the world file's frame.
BARN_START = (-2.0, 3.0, 90.0)
BARN_GOAL = (-2.0, 13.0)
BARN_GOAL_RADIUS = 1.0
#: BARN's standard test worlds: every sixth of its 300.
BARN_TEST = frozenset(range(0, 300, 6))
#: BARN's worlds are 0..299.
BARN_COUNT = 300
#: ``path_N.npy`` rows are (column, row) cells of this size (m) ...
BARN_CELL = 0.15
#: ... with cell (c, r) at x = 0.15 c - 0.075 - 4.5, y = 0.15 r + 0.075 + 5 (README).
BARN_ORIGIN = (-0.075 - 4.5, 0.075 + 5.0)
#: Generated worlds from this seed up are test worlds; below it, train.
GENERATED_TEST_SEED = 10_000
#: Where BARN's worlds are looked for when neither ``--barn-dir`` nor ``$HSOC_BARN_DIR`` says.
BARN_DIR_ENV = "HSOC_BARN_DIR"
#: World files a folder corpus takes, by ending.
WORLD_SUFFIXES = (".toml", ".world", ".world.gz", ".sdf", ".sdf.gz", ".yaml", ".yml", ".map")
#: Sidecars (a map's start and goal) are not worlds of their own.
SIDECAR_SUFFIX = ".task.toml"

SPLIT: dict[str, str] = {
    "rule": "settings are chosen only on train worlds; test worlds are declared before running",
    "barn_test": "BARN worlds 0, 6, ..., 294 (0-144 shipped, 150-294 held back outside the repo)",
    "barn_train": "every other BARN world",
    "generated_train": f"generated seeds < {GENERATED_TEST_SEED}",
    "generated_test": f"generated seeds >= {GENERATED_TEST_SEED}",
    "user": "a user's folder of maps: test",
}

_BARN_NAME = re.compile(r"^world_(\d+)\.world(\.gz)?$")


class CorpusError(ValueError):
    """A corpus name that does not resolve: an unknown form, a missing folder, no worlds."""


@dataclass(frozen=True)
class WorldSpec:
    """One world of a corpus: how to load it, its split, and what the protocol gives with it.

    ``kind``: ``file`` (``path``, with the task overrides in ``task``) or ``generated``
    (``family``, ``seed``). ``barn_index``: BARN's world number (its difficulty order), else None.
    ``reference_m``: the length of BARN's reference path (start, ``path_N.npy``, goal), which
    BARN's optimal time uses; None for other worlds (our planner's length is used instead).
    """

    name: str
    kind: str
    split: str
    path: str | None = None
    family: str | None = None
    seed: int | None = None
    barn_index: int | None = None
    reference_m: float | None = None
    task: dict[str, Any] = field(default_factory=dict)

    def load(self) -> World:
        """The world, loaded or generated; ``WorldError`` when it cannot be."""
        if self.kind == "generated":
            from hsoc.server.sim.generate import generate

            assert self.family is not None and self.seed is not None
            return generate(self.family, self.seed)[1]
        from hsoc.server.sim import load_world

        assert self.path is not None
        return load_world(self.path, **self.task)

    def label(self) -> dict[str, Any]:
        """What a results file records of it."""
        out: dict[str, Any] = {"name": self.name, "kind": self.kind, "split": self.split}
        for k in ("path", "family", "seed", "barn_index", "reference_m"):
            v = getattr(self, k)
            if v is not None:
                out[k] = os.path.basename(v) if k == "path" else v
        return out


# ---------------------------------------------------------------- BARN


def barn_dir(explicit: str | None = None) -> Path:
    """The folder of BARN's worlds: ``explicit``, ``$HSOC_BARN_DIR``, or the workplace's copy."""
    candidates = [explicit] if explicit else []
    if not explicit:
        env = os.environ.get(BARN_DIR_ENV)
        if env:
            candidates.append(env)
        candidates.append(str(Path(__file__).resolve().parents[3] / "shared" / "barn"))
    for c in candidates:
        if c and Path(c).is_dir():
            return Path(c)
    where = explicit or f"${BARN_DIR_ENV} or ../shared/barn"
    raise CorpusError(
        f"BARN worlds not found ({where}): give --barn-dir DIR, a folder of the challenge's "
        "world_N.world[.gz] files (and path_N.npy, its reference paths)"
    )


def barn_reference_length(path_npy: Path) -> float | None:
    """BARN's reference path length (m): start, the cells of ``path_N.npy``, goal; None if absent.

    As the challenge's ``run.py`` computes it for the optimal time.
    """
    if not path_npy.is_file():
        return None
    import numpy as np

    try:
        cells = np.load(path_npy, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise CorpusError(f"{path_npy.name}: not a BARN path file: {e}") from None
    cells = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    pts = np.column_stack(
        [cells[:, 0] * BARN_CELL + BARN_ORIGIN[0], cells[:, 1] * BARN_CELL + BARN_ORIGIN[1]]
    )
    pts = np.vstack([BARN_START[:2], pts, BARN_GOAL])
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))


def barn_spec(path: Path) -> WorldSpec | None:
    """A BARN world file as a spec with BARN's task, or None when the name is not BARN's."""
    m = _BARN_NAME.match(path.name)
    if m is None:
        return None
    index = int(m.group(1))
    ref = barn_reference_length(path.with_name(f"path_{index}.npy"))
    return WorldSpec(
        name=f"barn-{index}",
        kind="file",
        split="test" if index in BARN_TEST else "train",
        path=str(path),
        barn_index=index,
        reference_m=None if ref is None else round(ref, 4),
        task={"start": BARN_START, "goal": BARN_GOAL, "goal_radius": BARN_GOAL_RADIUS},
    )


def _barn(which: str, directory: str | None) -> list[WorldSpec]:
    root = barn_dir(directory)
    specs = [s for p in sorted(root.iterdir()) if (s := barn_spec(p)) is not None]
    specs.sort(key=lambda s: s.barn_index or 0)
    if which == "barn":
        specs = [s for s in specs if s.split == "test"]
    elif which == "barn-train":
        specs = [s for s in specs if s.split == "train"]
    if not specs:
        raise CorpusError(f"{root}: no BARN worlds ({which}) there")
    return specs


# ---------------------------------------------------------------- the other forms


def _generated(text: str) -> list[WorldSpec]:
    parts = text.split(":")
    if len(parts) not in (3, 4):
        raise CorpusError(f"{text!r}: write generated:FAMILY:COUNT or generated:FAMILY:COUNT:FIRST")
    from hsoc.server.sim.generate import FAMILIES

    family = parts[1]
    if family not in FAMILIES:
        raise CorpusError(f"{text!r}: no family {family!r} (families: {', '.join(FAMILIES)})")
    try:
        count = int(parts[2])
        first = int(parts[3]) if len(parts) == 4 else GENERATED_TEST_SEED
    except ValueError:
        raise CorpusError(f"{text!r}: COUNT and FIRST must be integers") from None
    if count < 1 or first < 0:
        raise CorpusError(f"{text!r}: COUNT must be >= 1 and FIRST >= 0")
    return [
        WorldSpec(
            name=f"{family}-{seed}",
            kind="generated",
            split="test" if seed >= GENERATED_TEST_SEED else "train",
            family=family,
            seed=seed,
        )
        for seed in range(first, first + count)
    ]


def _is_world_file(p: Path) -> bool:
    n = p.name
    return p.is_file() and n.endswith(WORLD_SUFFIXES) and not n.endswith(SIDECAR_SUFFIX)


def _folder(root: Path) -> list[WorldSpec]:
    files = sorted(p for p in root.iterdir() if _is_world_file(p))
    if not files:
        raise CorpusError(f"{root}: no world files there ({', '.join(WORLD_SUFFIXES)})")
    return [_file_spec(p) for p in files]


def _file_spec(p: Path) -> WorldSpec:
    spec = barn_spec(p)
    if spec is not None:
        return spec
    name = p.name
    for suffix in sorted(WORLD_SUFFIXES, key=len, reverse=True):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    return WorldSpec(name=name, kind="file", split="test", path=str(p))


def resolve(text: str, barn_dir: str | None = None) -> list[WorldSpec]:
    """The corpus ``text`` names (see the module docstring); ``CorpusError`` when it names none.

    Forms: ``barn`` (BARN's shipped test worlds), ``barn-train``, ``barn-train:COUNT`` (that
    many train worlds spread evenly over BARN's difficulty order), ``barn-all``,
    ``generated:FAMILY:COUNT[:FIRST]``, a folder of world files, one world file, or a shipped
    world's name.
    """
    if text in ("barn", "barn-all", "barn-train"):
        return _barn(text, barn_dir)
    if text.startswith("barn-train:"):  # a sample for a settings sweep
        count = text.partition(":")[2]
        if not count.isdigit() or int(count) < 1:
            raise CorpusError(f"{text!r}: write barn-train:COUNT with COUNT >= 1")
        return evenly(_barn("barn-train", barn_dir), int(count))
    if text.startswith("generated:"):
        return _generated(text)
    p = Path(text)
    if p.is_dir():
        return _folder(p)
    if p.is_file():
        return [_file_spec(p)]
    from hsoc.server.sim import world_names

    if text in world_names():
        return [WorldSpec(name=text, kind="file", split="shipped", path=text)]
    raise CorpusError(
        f"{text!r}: not a corpus (barn, barn-train[:COUNT], barn-all, "
        "generated:FAMILY:COUNT[:FIRST]), a folder, a world file or a shipped world"
    )


def evenly(specs: list[WorldSpec], n: int) -> list[WorldSpec]:
    """``n`` specs spread evenly over ``specs`` (all of them when there are fewer)."""
    if len(specs) <= n:
        return list(specs)
    step = (len(specs) - 1) / max(1, n - 1)
    return [specs[math.floor(i * step + 0.5)] for i in range(n)]
