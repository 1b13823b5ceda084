"""Fuzz the Pioneer and SICK stream parsers (and the strict decoders) with random and mutated
bytes; report what they found and whether anything broke.

    python -m tests.fuzz.run_parsers --inputs 1000000 --seed 1

Each input goes, in random chunks, through a fresh :class:`PioneerStream` and a fresh
:class:`SickStream` (directions rotate), and through ``decode_packet``/``decode_telegram``;
every packet found is run through the typed accessors. It also feeds one long-lived parser of
each kind with all inputs back to back. Checked:

1. ``feed``/``flush`` raise nothing at all; the strict decoders raise only PioneerError /
   SickError.
2. Every byte is accounted for (in a packet, counted as garbage, or pending), and the pending
   buffer stays below one maximal frame.
3. Oracle inputs -- clean frames with garbage and mutated frames between them -- give back
   every clean frame, in order. A clean frame can only be lost to a valid frame in the garbage
   (a mutation that kept or created one, or bytes that happen to pass the checksum) that starts
   before it and overlaps it: every loss is checked for such a frame by brute force.

Input kinds: uniformly random bytes; bytes from a "protocol alphabet" (FA FB 02 80 06 15 ...);
single corpus frames with 1-4 mutations (bit flips, byte sets, inserts, deletes, truncation,
duplication, a rewritten length field, splices of two frames); "reframed" frames (content
mutated, then framed again with a correct checksum, so the typed decoders see it); oracle
streams. The corpus holds every builder's output in both protocols, SIPs, CONFIGpac, scans.
Exit status 1 if (1) or (2) failed or a clean frame was lost without such an overlapping frame.
Single-threaded on purpose (the machine is shared).
"""

from __future__ import annotations

import argparse
import random
import sys
import time
import traceback
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from hsoc.protocol.pioneer import (
    Command,
    ConfigPacket,
    Direction,
    EncoderPacket,
    PioneerError,
    PioneerStream,
    RawPacket,
    RobotIdentity,
    SimLaserPacket,
    Sip,
    SyncEcho,
    checksum,
    command_to_si,
    decode_packet,
    decode_server_packet,
    encode_packet,
    units_for,
    validate_command,
)
from hsoc.protocol.pioneer import commands as pc
from hsoc.protocol.sick import (
    PLS_FORMAT,
    PLS_PASSWORD,
    RangeUnit,
    Scan,
    SickError,
    SickStream,
    Telegram,
    TypeReply,
    VariantReply,
    crc16,
    decode_any,
    decode_telegram,
)
from hsoc.protocol.sick import Direction as SickDirection
from hsoc.protocol.sick import commands as sc

UNITS = units_for("p3dx")
ALPHABET = bytes([0xFA, 0xFB, 0x02, 0x80, 0x06, 0x15, 0x00, 0x03, 0x3B, 0x1B, 0x2B, 0x32, 0x33])
ALPHABET += bytes([0xB0, 0xA0, 0x20, 0x24, 0xFF, 0x01, 0x69, 0x41, 0x16, 0x0A])
PIONEER_MAX_FRAME = 255 + 3
SICK_MAX_FRAME = 4 + 812 + 2


# ---------------------------------------------------------------- corpus


def pioneer_corpus(rng: random.Random) -> list[bytes]:
    cmds = [
        pc.pulse(), pc.sync_request(0), pc.sync_request(1), pc.sync_request(2), pc.open_(1),
        pc.close(1), pc.enable(True), pc.enable(False), pc.config_request(), pc.sonar(True),
        pc.vel(250), pc.vel(-200), pc.rvel(10), pc.rvel(-10), pc.head(270), pc.dhead(-12),
        pc.setv(2200), pc.setrv(500), pc.seta(-300), pc.stop(), pc.e_stop(), pc.seto(),
        pc.seto((100, -200, 90)), pc.polling(range(1, 8)), pc.vel2(-1, 1),
        pc.vel2(-1, 1, style="player"), pc.digout(0xF0, 0x30), pc.hostbaud(38400),
        pc.sim_set_pose(5090, -3580, 359), pc.sim_reset(), pc.command(15, b"\x10\x20" * 5),
    ]  # fmt: skip
    frames = [c.encode() for c in cmds]
    frames += [SyncEcho(0).encode(), SyncEcho(1).encode()]
    frames += [RobotIdentity("MyRobot", "Pioneer", "psos1m").encode()]
    frames += [ConfigPacket(robot_type="Pioneer", subtype="p3dx", name="r", watchdog=2000).encode()]
    frames += [EncoderPacket(-5, 123456).encode()]
    frames += [SimLaserPacket(1, 2, 3, 181, 0, tuple(range(0, 4000, 100))).encode()]
    for model in ("p3dx", "psos1m"):
        units = units_for(model)
        for _ in range(8):
            sonar = {k: rng.uniform(0.1, 5.0) for k in rng.sample(range(16), rng.randint(0, 8))}
            sip = Sip.from_si(
                units,
                x=rng.uniform(-0.8, 0.8),
                y=rng.uniform(-0.8, 0.8),
                th=rng.uniform(-3, 3),
                v=rng.uniform(-0.5, 0.5),
                w=rng.uniform(-1, 1),
                sonar=sonar,
                extended=rng.random() < 0.5,
            )
            frames.append(sip.encode())
    return frames


def sick_corpus(rng: random.Random) -> list[bytes]:
    items: list[Telegram | sc.ModeChange | sc.VariantRequest | sc.ModeReply | VariantReply] = [
        sc.start_continuous(), sc.stop_continuous(), sc.set_baud(38400), sc.set_baud(500000),
        sc.install_mode(), sc.install_mode(PLS_PASSWORD), sc.status_request(), sc.type_request(),
        sc.variant_request(180, 50), sc.variant_request(100, 25), sc.reset(),
        sc.continuous_subrange(1, 181), sc.read_config(), sc.write_config(bytes(32)),
        sc.ModeReply(0), sc.ModeReply(1), VariantReply(True, 180, 50), sc.nack_telegram(),
        sc.status_reply(bytes(range(60))), sc.config_reply(bytes(32)),
    ]  # fmt: skip
    frames = [x.encode() for x in items]
    frames += [TypeReply("LMS200;30106").encode(), TypeReply("PLS", power_on=True).encode()]
    for n in (181, 361, 101, 5):
        for units in (RangeUnit.MM, RangeUnit.CM):
            vals = tuple(rng.randrange(0, 0x10000) for _ in range(n))
            rt = rng.randrange(256) if rng.random() < 0.3 else None
            frames.append(Scan(vals, units, realtime_index=rt).encode())
    return frames


# ---------------------------------------------------------------- mutation


def mutate(rng: random.Random, frame: bytes, others: list[bytes]) -> bytes:
    b = bytearray(frame)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(8)
        n = len(b)
        if n == 0:
            b += rng.randbytes(rng.randint(1, 8))
            continue
        i = rng.randrange(n)
        if op == 0:
            b[i] ^= 1 << rng.randrange(8)
        elif op == 1:
            b[i] = rng.randrange(256)
        elif op == 2:
            b[i:i] = rng.randbytes(rng.randint(1, 8))
        elif op == 3:
            del b[i : i + rng.randint(1, 8)]
        elif op == 4:
            del b[i:]
        elif op == 5:
            j = rng.randrange(n)
            b[i:i] = b[j : j + rng.randint(1, 16)]
        elif op == 6 and n > 4:  # rewrite the length field of either protocol
            if b[0] == 0x02:
                b[2:4] = rng.randrange(0x10000).to_bytes(2, "little")
            else:
                b[2] = rng.randrange(256)
        else:
            other = rng.choice(others)
            b = b[:i] + other[rng.randrange(len(other) + 1) :]
    return bytes(b)


def reframe(rng: random.Random, frame: bytes, others: list[bytes]) -> bytes:
    """Mutate a frame's content, then frame it again with a correct checksum/CRC: structurally
    odd packets that reach the typed decoders."""
    if frame[:2] == b"\xfa\xfb":
        pkt = decode_packet(frame)
        ptype = pkt.ptype if rng.random() < 0.7 else rng.randrange(256)
        data = mutate(rng, pkt.data, others) if pkt.data or rng.random() < 0.5 else b""
        return encode_packet(ptype, data[:252], max_size=PIONEER_MAX_FRAME)
    tg = decode_telegram(frame)
    code = tg.command if rng.random() < 0.7 else rng.randrange(256)
    data = mutate(rng, tg.data, others) if tg.data else rng.randbytes(rng.randint(0, 8))
    return Telegram(code, data[:810], tg.status, tg.address).encode()


def random_bytes(rng: random.Random, max_size: int) -> bytes:
    return rng.randbytes(rng.randint(0, max_size))


def alphabet_bytes(rng: random.Random, max_size: int) -> bytes:
    n = rng.randint(0, max_size)
    return bytes(rng.choices(ALPHABET, k=n))


def garbage(rng: random.Random, corpus: list[bytes]) -> bytes:
    k = rng.randrange(4)
    if k == 0:
        return b""
    if k == 1:
        return rng.randbytes(rng.randint(1, 40))
    if k == 2:
        return alphabet_bytes(rng, 20)
    return mutate(rng, rng.choice(corpus), corpus)


# ---------------------------------------------------------------- running


@dataclass
class FuzzResult:
    inputs: int = 0
    bytes_in: int = 0
    seconds: float = 0.0
    kinds: Counter[str] = field(default_factory=Counter)
    pioneer: Counter[str] = field(default_factory=Counter)
    sick: Counter[str] = field(default_factory=Counter)
    typed: Counter[str] = field(default_factory=Counter)
    unexpected: list[str] = field(default_factory=list)
    invariant_failures: list[str] = field(default_factory=list)
    oracle_frames: int = 0
    lost: int = 0
    lost_unexplained: int = 0
    lost_examples: list[str] = field(default_factory=list)
    accidental: int = 0
    max_pending_pioneer: int = 0
    max_pending_sick: int = 0

    @property
    def ok(self) -> bool:
        return not self.unexpected and not self.invariant_failures and not self.lost_unexplained


def _chunks(rng: random.Random, data: bytes) -> list[bytes]:
    cuts = sorted(rng.randrange(len(data) + 1) for _ in range(rng.randrange(4)))
    out, prev = [], 0
    for c in cuts:
        out.append(data[prev:c])
        prev = c
    out.append(data[prev:])
    return out


def _lost_indices(expected: Sequence[object], got: Sequence[object]) -> list[int]:
    """Indices of ``expected`` missing from ``got`` taken as an in-order subsequence."""
    lost, j = [], 0
    for idx, e in enumerate(expected):
        k = j
        while k < len(got) and got[k] != e:
            k += 1
        if k == len(got):
            lost.append(idx)
        else:
            j = k + 1
    return lost


def _pioneer_frame_end(data: bytes, c: int) -> int | None:
    """End of a frame with a valid checksum starting at ``c``, if there is one."""
    if data[c : c + 2] != b"\xfa\xfb" or c + 3 > len(data):
        return None
    count = data[c + 2]
    end = c + 3 + count
    if count < 3 or end > len(data):
        return None
    ok = checksum(data[c + 3 : end - 2]) == int.from_bytes(data[end - 2 : end], "big")
    return end if ok else None


def _sick_frame_end(data: bytes, c: int) -> int | None:
    if data[c] != 0x02 or c + 4 > len(data):
        return None
    length = data[c + 2] | (data[c + 3] << 8)
    end = c + 4 + length + 2
    lo = 2 if data[c + 1] & 0x80 else 1
    if not lo <= length <= 812 or end > len(data):
        return None
    return (
        end if crc16(data[c : end - 2]) == int.from_bytes(data[end - 2 : end], "little") else None
    )


def _explained(data: bytes, start: int, frame_end: Callable[[bytes, int], int | None]) -> bool:
    """A clean frame at ``start`` can only be lost to a valid frame that starts before it and
    ends after its start (the parser consumed that one first). Is there one?"""
    for c in range(max(0, start - SICK_MAX_FRAME), start):
        end = frame_end(data, c)
        if end is not None and end > start:
            return True
    return False


class Runner:
    def __init__(self, seed: int, max_size: int) -> None:
        self.rng = random.Random(seed)
        self.max_size = max_size
        self.p_corpus = pioneer_corpus(self.rng)
        self.s_corpus = sick_corpus(self.rng)
        self.all_corpus = self.p_corpus + self.s_corpus
        self.res = FuzzResult()
        self.long_p = PioneerStream(Direction.FROM_SERVER)
        self.long_s = SickStream(SickDirection.FROM_SENSOR)

    def fail(self, what: str, data: bytes, exc: BaseException | None = None) -> None:
        detail = "" if exc is None else "".join(traceback.format_exception_only(exc)).strip()
        msg = f"{what}: {detail} input={data.hex()}"
        if len(self.res.unexpected) + len(self.res.invariant_failures) < 50:
            print("FAIL", msg[:2000], file=sys.stderr)
        (self.res.unexpected if exc is not None else self.res.invariant_failures).append(msg[:4000])

    def guarded(
        self, what: str, data: bytes, own: type[Exception], fn: Callable[..., object], *args: object
    ) -> None:
        try:
            fn(*args)
        except own:
            pass
        except Exception as e:
            self.fail(what, data, e)

    def one(self, i: int) -> None:
        rng = self.rng
        k = rng.randrange(10)
        expected_p: list[object] | None = None
        expected_s: list[object] | None = None
        if k < 2:
            kind, data = "random", random_bytes(rng, self.max_size)
        elif k < 3:
            kind, data = "alphabet", alphabet_bytes(rng, self.max_size)
        elif k < 6:
            kind = "mutated"
            data = mutate(rng, rng.choice(self.all_corpus), self.all_corpus)
        elif k < 8:
            kind = "reframed"
            data = reframe(rng, rng.choice(self.all_corpus), self.all_corpus)
        else:
            kind = "oracle"
            parts: list[bytes] = []
            expected_p, expected_s = [], []
            offsets_p: list[int] = []
            offsets_s: list[int] = []
            at = 0
            for _ in range(rng.randint(1, 5)):
                g = garbage(rng, self.all_corpus)
                frame = rng.choice(self.all_corpus)
                parts += [g, frame]
                at += len(g)
                if frame[:2] == b"\xfa\xfb":
                    expected_p.append(decode_packet(frame))
                    offsets_p.append(at)
                else:
                    expected_s.append(decode_telegram(frame))
                    offsets_s.append(at)
                at += len(frame)
            parts.append(garbage(rng, self.all_corpus))
            data = b"".join(parts)
        res = self.res
        res.inputs += 1
        res.bytes_in += len(data)
        res.kinds[kind] += 1
        decode = expected_p is None
        pdir = Direction.FROM_SERVER if i & 1 else Direction.FROM_CLIENT
        sdir = (None, SickDirection.FROM_SENSOR, SickDirection.TO_SENSOR)[i % 3]
        if expected_s is not None:
            sdir = None
        chunks = _chunks(rng, data)
        p_out = self.run_pioneer(data, chunks, pdir, decode)
        s_out = self.run_sick(data, chunks, sdir, decode)
        if expected_p is not None and expected_s is not None:
            s_tel = [x for x in s_out if isinstance(x, Telegram)]
            checks = (
                (expected_p, offsets_p, p_out, _pioneer_frame_end),
                (expected_s, offsets_s, s_tel, _sick_frame_end),
            )
            for expected, offsets, got, frame_end in checks:
                res.oracle_frames += len(expected)
                lost = _lost_indices(expected, got)
                res.lost += len(lost)
                res.accidental += len(got) - (len(expected) - len(lost))
                for idx in lost:
                    if _explained(data, offsets[idx], frame_end):
                        if len(self.res.lost_examples) < 5:
                            self.res.lost_examples.append(f"at {offsets[idx]}: {data.hex()}")
                    else:
                        res.lost_unexplained += 1
                        self.fail(f"oracle: clean frame at offset {offsets[idx]} lost", data)
        self.guarded("decode_packet", data, PioneerError, decode_packet, data)
        self.guarded("decode_telegram", data, SickError, decode_telegram, data)
        if i % 4 == 0 and len(data) >= 1:
            raw = RawPacket(0x32, data[1:])
            self.guarded("Sip.decode", data, PioneerError, Sip.decode, raw)
            scan = Telegram.reply(0xB0, data[1:300], status=0x10)
            self.guarded("Scan.from_telegram", data, SickError, Scan.from_telegram, scan)
        # the long-lived parsers get everything, unflushed
        for chunk in chunks:
            try:
                self.long_p.feed(chunk)
                self.long_s.feed(chunk)
            except Exception as e:
                self.fail("long-lived feed raised", data, e)
        res.max_pending_pioneer = max(res.max_pending_pioneer, self.long_p.pending)
        res.max_pending_sick = max(res.max_pending_sick, self.long_s.pending)
        if self.long_p.pending > PIONEER_MAX_FRAME or self.long_s.pending > SICK_MAX_FRAME:
            self.fail("long-lived pending buffer grew past one frame", data)

    def run_pioneer(
        self, data: bytes, chunks: list[bytes], direction: Direction, decode: bool
    ) -> list[object]:
        s = PioneerStream(direction, decode=decode)
        out: list[object] = []
        try:
            for c in chunks:
                out += s.feed(c)
            out += s.flush()
        except Exception as e:
            self.fail("PioneerStream.feed/flush raised", data, e)
            return out
        if s.pending or s.bytes_in != s.packet_bytes + s.garbage_bytes:
            self.fail("PioneerStream byte accounting", data)
        for key, v in s.stats().items():
            self.res.pioneer[key] += v
        for item in out:
            self.res.typed[type(item).__name__] += 1
            if isinstance(item, Command):
                self.guarded("validate_command", data, PioneerError, validate_command, item)
                self.guarded("command_to_si", data, PioneerError, command_to_si, item, UNITS)
            elif isinstance(item, RawPacket):
                self.guarded("decode_server_packet", data, PioneerError, decode_server_packet, item)
            elif isinstance(item, Sip):
                self.guarded("Sip.to_si", data, PioneerError, item.to_si, UNITS)
        return out

    def run_sick(
        self, data: bytes, chunks: list[bytes], direction: SickDirection | None, decode: bool
    ) -> list[object]:
        s = SickStream(direction, decode=decode)
        out: list[object] = []
        try:
            for c in chunks:
                out += s.feed(c)
            out += s.flush()
        except Exception as e:
            self.fail("SickStream.feed/flush raised", data, e)
            return out
        if s.pending or s.bytes_in != s.telegram_bytes + s.acks + s.naks + s.garbage_bytes:
            self.fail("SickStream byte accounting", data)
        for key, v in s.stats().items():
            self.res.sick[key] += v
        for item in out:
            self.res.typed[type(item).__name__] += 1
            if isinstance(item, Telegram):
                self.guarded("decode_any", data, SickError, decode_any, item)
            elif isinstance(item, Scan):
                self.guarded("Scan.ranges_m", data, SickError, item.ranges_m, PLS_FORMAT)
        return out


def run(inputs: int, seed: int = 1, max_size: int = 512, progress: int = 0) -> FuzzResult:
    runner = Runner(seed, max_size)
    t0 = time.perf_counter()
    for i in range(inputs):
        runner.one(i)
        if progress and (i + 1) % progress == 0:
            dt = time.perf_counter() - t0
            print(f"  {i + 1:>9} inputs  {dt:7.1f} s  {(i + 1) / dt:8.0f}/s", file=sys.stderr)
    runner.res.seconds = time.perf_counter() - t0
    return runner.res


def report(res: FuzzResult, seed: int) -> str:
    mb = res.bytes_in / 1e6
    lines = [
        f"fuzz: {res.inputs} inputs ({mb:.1f} MB), seed {seed}, {res.seconds:.1f} s "
        f"({res.inputs / max(res.seconds, 1e-9):.0f} inputs/s)",
        "  kinds: " + ", ".join(f"{k} {v}" for k, v in sorted(res.kinds.items())),
        "  PioneerStream totals: " + ", ".join(f"{k} {v}" for k, v in res.pioneer.items()),
        "  SickStream totals:    " + ", ".join(f"{k} {v}" for k, v in res.sick.items()),
        "  typed items: " + ", ".join(f"{k} {v}" for k, v in res.typed.most_common()),
        f"  oracle: {res.oracle_frames} clean frames, {res.lost} lost "
        f"({res.lost_unexplained} not explained by a valid frame in the garbage overlapping "
        f"them), {res.accidental} extra valid frames found in the garbage",
        f"  long-lived parsers: max pending {res.max_pending_pioneer} B (Pioneer, limit "
        f"{PIONEER_MAX_FRAME}), {res.max_pending_sick} B (SICK, limit {SICK_MAX_FRAME})",
        f"  unexpected exceptions: {len(res.unexpected)}; invariant failures: "
        f"{len(res.invariant_failures)}",
        "  RESULT: " + ("OK" if res.ok else "FAILED"),
    ]
    for ex in res.lost_examples[:2]:
        lines.insert(-1, f"  explained loss, clean frame {ex[:160]}...")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--inputs", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-size", type=int, default=512, help="longest random input (bytes)")
    ap.add_argument("--progress", type=int, default=100_000, help="report every N inputs (0: off)")
    args = ap.parse_args(argv)
    res = run(args.inputs, args.seed, args.max_size, args.progress)
    print(report(res, args.seed))
    return 0 if res.ok else 1


if __name__ == "__main__":
    sys.exit(main())
