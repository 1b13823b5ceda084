"""A small strict reader of flat YAML (``key: value`` lines), enough for map_server's map files.

ROS map YAMLs are one level of ``key: value`` with numbers, strings, booleans and one flow list
(``origin: [-10.0, -10.0, 0.0]``). This reads exactly that, without PyYAML (not a dependency),
and refuses anything else -- nesting, flow mappings, anchors, multi-line strings, a repeated
key -- with the line number::

    from hsoc.server.sim.flatyaml import parse_flat_yaml
    entries = parse_flat_yaml(text, "map.yaml")
    entries["resolution"].value, entries["resolution"].line     # 0.05, 2

Scalars are typed as YAML 1.1 does for these files: integers, floats (``1e-3``, ``.5``),
booleans (``true``/``false``/``yes``/``no``/``on``/``off``), quoted or plain strings.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

from .world import WorldError

Scalar = int | float | bool | str
Fail = Callable[[str], WorldError]

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*")
_INT = re.compile(r"[-+]?[0-9]+")
_FLOAT = re.compile(r"[-+]?(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+)(?:[eE][-+]?[0-9]+)?")
_TRUE = frozenset({"true", "yes", "on"})
_FALSE = frozenset({"false", "no", "off"})
#: Plain scalars may not start with these YAML indicators (anchors, tags, block scalars, ...).
_INDICATORS = frozenset("&*!|>%@`{")


@dataclass(frozen=True)
class Entry:
    """One ``key: value`` line: the typed value and its 1-based line number."""

    value: Scalar | list[Scalar]
    line: int


def parse_flat_yaml(text: str, label: str) -> dict[str, Entry]:
    """The entries of a flat YAML document; raise WorldError naming ``label`` and the line."""
    out: dict[str, Entry] = {}
    for n, raw in enumerate(text.splitlines(), start=1):

        def fail(reason: str, n: int = n) -> WorldError:
            return WorldError(f"{label}: line {n}: {reason}")

        line = _strip_comment(raw).rstrip()
        if not line.strip():
            continue
        if line in ("---", "...") or line.startswith("%YAML"):
            continue
        if line[0] in " \t":
            raise fail(
                "nested or indented values are not supported (a map file is flat key: value)"
            )
        if line.startswith("- "):
            raise fail("a list item at the top level: expected key: value")
        key, sep, rest = line.partition(":")
        key = key.strip()
        if not sep or (rest and rest[0] not in " \t"):
            raise fail(f"expected key: value, got {raw.strip()!r}")
        key = _unquote_key(key)
        if not _KEY.fullmatch(key):
            raise fail(f"{key!r} is not a plain key")
        if key in out:
            raise fail(f"{key}: repeated (first on line {out[key].line})")
        value = rest.strip()
        if not value:
            raise fail(f"{key}: has no value (nested mappings are not supported)")
        out[key] = Entry(_value(value, fail), n)
    return out


def _strip_comment(line: str) -> str:
    """``line`` without a trailing ``# comment`` (a ``#`` at the start or after whitespace,
    outside quotes)."""
    quote = ""
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "\"'" and (i == 0 or line[i - 1] in " \t:[,"):
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1] in " \t"):
            return line[:i]
    return line


def _unquote_key(key: str) -> str:
    if len(key) >= 2 and key[0] == key[-1] and key[0] in "\"'":
        return key[1:-1]
    return key


def _value(text: str, fail: Fail) -> Scalar | list[Scalar]:
    if text.startswith("["):
        if not text.endswith("]"):
            raise fail(f"an unclosed flow list: {text!r}")
        inner = text[1:-1].strip()
        if not inner:
            return []
        items = [s.strip() for s in inner.split(",")]
        if any(not s or s[0] in "[{" for s in items):
            raise fail(f"a flow list of plain values is expected, got {text!r}")
        return [_scalar(s, fail) for s in items]
    return _scalar(text, fail)


def _scalar(text: str, fail: Fail) -> Scalar:
    if text[0] in "\"'":
        q = text[0]
        if len(text) < 2 or text[-1] != q:
            raise fail(f"an unclosed quoted string: {text!r}")
        body = text[1:-1]
        if q == "'":
            return body.replace("''", "'")
        return body.replace('\\"', '"').replace("\\\\", "\\")
    if text[0] in _INDICATORS:
        raise fail(f"YAML feature not supported in a map file: {text!r}")
    low = text.lower()
    if low in _TRUE:
        return True
    if low in _FALSE:
        return False
    if _INT.fullmatch(text):
        return int(text)
    if _FLOAT.fullmatch(text):
        return float(text)
    return text
