"""What every part of the coordination module is: a name, its parameters, its per-run state."""

from __future__ import annotations

import math
from typing import Any, ClassVar


class Part:
    """One named part: its parameters (:attr:`PARAMS`, attributes of the same names), the
    stage it acts at, and its per-run state (:meth:`reset`)."""

    #: The part's name in a parts list and in dotted settings.
    name: ClassVar[str] = ""
    #: What it does, in a few words (the ablation's tables, ``hsoc bench ablate``).
    what: ClassVar[str] = ""
    #: Its parameters, in order.
    PARAMS: ClassVar[tuple[str, ...]] = ()
    #: The slot it fills (exactly one part per slot), or "" for an optional part.
    slot: ClassVar[str] = ""
    #: Learning events the part fires (``CoordinationModule.learn`` accepts them).
    events: ClassVar[tuple[str, ...]] = ()

    def params(self) -> dict[str, Any]:
        """Its parameters, exactly as given."""
        return {k: getattr(self, k) for k in self.PARAMS}

    def reset(self) -> None:
        """Forget the per-run state (a new run, or ``CoordinationModule.reset``)."""

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.params() == self.params()

    def __hash__(self) -> int:
        return hash((self.name, tuple(self.params().items())))

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


#: The largest count a part takes: cycles and steps (a day at 10 Hz is 864,000) ...
MAX_CYCLES = 10_000_000
#: ... and sizes that become arrays (sensors, fields kept for credit).
MAX_SIZE = 10_000


def _count(key: str, value: Any, lo: int, hi: int = MAX_CYCLES) -> int:
    """``value`` as a whole number in ``[lo, hi]``; ValueError naming ``key`` otherwise (a
    state file's ``Infinity`` or ``1e300`` included)."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value != int(value) or not lo <= value <= hi:
        raise ValueError(f"{key} must be a whole number in [{lo}, {hi}], got {value!r}")
    return int(value)
