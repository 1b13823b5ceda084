"""Shared by the serial framers' tests (Pioneer packets, SICK telegrams)."""

from __future__ import annotations

from typing import Any

from hsoc.protocol.framing import FrameStream


def feed_in_chunks(stream: FrameStream[Any], data: bytes, cuts: list[int]) -> list[object]:
    """Feed ``data`` cut at the positions ``cuts`` (modulo its length, any order), then flush."""
    out: list[object] = []
    prev = 0
    for c in sorted(c % (len(data) + 1) for c in cuts):
        out += stream.feed(data[prev:c])
        prev = c
    out += stream.feed(data[prev:])
    out += stream.flush()
    return out
