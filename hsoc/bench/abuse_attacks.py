"""The attacks of ``hsoc bench abuse``: what each sends, how fast and from how many names.

Each attack is a :class:`Attack` (its rate is asked, not promised: the bench reports the rate
reached) and a plan (:data:`PLANS`): the command keys to send on and the payloads to send round
and round, made once from a seeded generator so every run sends the same bytes.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hsoc.bench.abuse_holder import HOLDER


@dataclass(frozen=True, slots=True)
class Attack:
    """One attack: what it sends, how fast (messages a second) and from how many names."""

    name: str
    what: str
    rate: float
    senders: int


ATTACKS: tuple[Attack, ...] = (
    Attack("oversize", "1 MiB random payloads (the inbox reads 16 KiB at most)", 256, 1),
    Attack("many-senders", "small VEL and OPEN commands from 200 sender names", 20_000, 200),
    Attack("fuzz", "random bytes, bad msgpack, broken commands, bad key chunks", 5_000, 8),
    Attack("refused", "valid OPEN, VEL, SETA, SIM_LOAD_WORLD from 4 non-holders", 5_000, 4),
    Attack("sim-step", "SIM_STEP 1000 from a non-holder", 1_000, 1),
)
BY_NAME = {a.name: a for a in ATTACKS}


def parse_attacks(text: str | None) -> list[Attack]:
    """``oversize,fuzz`` -> those attacks, in the order given; None or "all": every one."""
    if text is None or text == "all":
        return list(ATTACKS)
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in BY_NAME]
    if unknown or not names:
        raise ValueError(
            f"unknown attack(s) {', '.join(unknown) or '(none given)'}; known: {', '.join(BY_NAME)}"
        )
    return [BY_NAME[n] for n in names]


# ---------------------------------------------------------------- what the attacker sends

#: (the command keys to send on, [(index of the key, payload)]) for one attack.
Plan = tuple[list[str], list[tuple[int, bytes]]]


def _oversize(rid: str, rng: random.Random) -> Plan:
    return [_key(rid, "evil")], [(0, rng.randbytes(1 << 20)) for _ in range(4)]


def _many_senders(rid: str, rng: random.Random) -> Plan:
    from hsoc.protocol import Cmd, Command, encode

    names = [f"flood{j:03d}" for j in range(200)]
    items = [(j, encode(Command(Cmd.VEL, 0.5, client=n, n=1))) for j, n in enumerate(names)]
    items += [(j, encode(Command(Cmd.OPEN, client=n, n=2))) for j, n in enumerate(names)]
    return [_key(rid, n) for n in names], items


def _refused(rid: str, rng: random.Random) -> Plan:
    from hsoc.protocol import Cmd, Command, encode

    names = [f"intruder{j}" for j in range(4)]
    cmds: list[tuple[Cmd, Any]] = [
        (Cmd.OPEN, None),
        (Cmd.VEL, 0.5),
        (Cmd.SETA, -0.01),
        (Cmd.SIM_LOAD_WORLD, "/etc/passwd"),
    ]
    items = [
        (j, encode(Command(c, a, client=n, n=i)))
        for i, (c, a) in enumerate(cmds)
        for j, n in enumerate(names)
    ]
    return [_key(rid, n) for n in names], items


def _sim_step(rid: str, rng: random.Random) -> Plan:
    from hsoc.protocol import Cmd, Command, encode

    return [_key(rid, "stepper")], [(0, encode(Command(Cmd.SIM_STEP, 1000, client="stepper")))]


def _fuzz(rid: str, rng: random.Random) -> Plan:
    # the last two names are no client names: the server must refuse them by the key alone
    names = [f"fuzz{j}" for j in range(6)] + ["x!y", "n" * 100]
    makers = (_random_bytes, _random_msgpack, _broken_command, _truncated, _mismatched, _nested)
    items = [(rng.randrange(len(names)), rng.choice(makers)(rng)) for _ in range(8192)]
    return [_key(rid, n) for n in names], items


def _key(rid: str, name: str) -> str:
    from hsoc.protocol import keys

    return f"{keys.robot(rid)}/cmd/{name}"  # not keys.cmd: it would refuse the bad names


def _random_bytes(rng: random.Random) -> bytes:
    return rng.randbytes(rng.randrange(1, 2048))


def _junk(rng: random.Random, depth: int = 0) -> Any:
    """A random msgpack-able value: numbers at the edges, text, bytes, lists, maps."""
    kinds = 7 if depth < 3 else 5
    k = rng.randrange(kinds)
    if k == 0:
        return rng.choice([0, -1, 2**63 - 1, -(2**63), 2**64 - 1, rng.randrange(-1000, 1000)])
    if k == 1:
        return rng.choice([float("nan"), float("inf"), -float("inf"), 1e308, rng.uniform(-9, 9)])
    if k == 2:
        return "".join(chr(rng.randrange(32, 0x2FFF)) for _ in range(rng.randrange(0, 80)))
    if k == 3:
        return rng.randbytes(rng.randrange(0, 200))
    if k == 4:
        return rng.choice([None, True, False])
    if k == 5:
        return [_junk(rng, depth + 1) for _ in range(rng.randrange(0, 6))]
    return {str(_junk(rng, 3))[:20]: _junk(rng, depth + 1) for _ in range(rng.randrange(0, 6))}


def _random_msgpack(rng: random.Random) -> bytes:
    import msgpack

    return bytes(msgpack.packb(_junk(rng), use_bin_type=True))


def _fuzz_cmd_name(rng: random.Random) -> Any:
    """A command field: a real name now and then (never E_STOP, PULSE or CONFIG, which a
    non-holder may send), else junk."""
    from hsoc.protocol import Cmd

    usable = [c.name for c in Cmd if c.name not in ("E_STOP", "PULSE", "CONFIG")]
    return rng.choice(usable) if rng.random() < 0.5 else _junk(rng, 2)


def _broken_command(rng: random.Random) -> bytes:
    import msgpack

    m: dict[str, Any] = {
        "v": rng.choice([1, 1, 1, 0, 99, "1"]),
        "type": rng.choice(["cmd", "cmds"]),
    }
    m["cmd"] = _fuzz_cmd_name(rng)
    m["arg"] = _junk(rng, 1)
    if m["type"] == "cmds":
        m["cmds"] = [[_fuzz_cmd_name(rng), _junk(rng, 2)] for _ in range(rng.randrange(0, 4))]
    if rng.random() < 0.5:
        m["client"] = rng.choice(["", "a" * 70, "bad name", "fuzz0", _junk(rng, 2)])
    return bytes(msgpack.packb(m, use_bin_type=True))


def _truncated(rng: random.Random) -> bytes:
    from hsoc.protocol import Cmd, Command, encode

    data = encode(Command(Cmd.VEL, 0.3, client="", n=rng.randrange(1, 1000)))
    return data[: rng.randrange(1, len(data))]


def _mismatched(rng: random.Random) -> bytes:
    """A valid command that names another client than its key does (forged identity)."""
    from hsoc.protocol import Cmd, Command, encode

    return encode(Command(Cmd.VEL, 0.3, client=HOLDER, n=rng.randrange(1, 1000)))


def _nested(rng: random.Random) -> bytes:
    depth = rng.randrange(100, 5000)
    return b"\x91" * depth + b"\xc0"  # [[[...[nil]...]]]


PLANS: dict[str, Callable[[str, random.Random], Plan]] = {
    "oversize": _oversize,
    "many-senders": _many_senders,
    "fuzz": _fuzz,
    "refused": _refused,
    "sim-step": _sim_step,
}
