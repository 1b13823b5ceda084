"""The dashboard's settings: where it listens, who may operate, how fast it streams.

::

    settings = Settings.from_env(zenoh=ZenohOptions.for_role("client"), tokens=["alice:s3cret"])
    app = create_app(settings)

Operator tokens come from ``--token`` and the environment variable ``HSOC_WEB_TOKENS``
(comma-separated); each is ``name:secret`` or a bare ``secret`` (operator name ``operator``).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from dataclasses import dataclass, field

from hsoc.protocol.zconf import ZenohOptions

TOKENS_ENV = "HSOC_WEB_TOKENS"
#: A token shorter than this is refused at start-up: it could be guessed.
MIN_TOKEN_LEN = 8
_NAME = re.compile(r"^[A-Za-z0-9_.\-]{1,32}$")


class SettingsError(ValueError):
    """A setting that cannot work (a short token, a bad operator name)."""


def parse_tokens(entries: Iterable[str]) -> dict[str, str]:
    """``["alice:s3cretpass", "longbaretoken"]`` -> ``{secret: operator name}``."""
    out: dict[str, str] = {}
    for raw in entries:
        for item in raw.split(","):
            item = item.strip()
            if not item:
                continue
            name, sep, secret = item.partition(":")
            if not sep:
                name, secret = "operator", item
            if not _NAME.match(name):
                raise SettingsError(
                    f"operator name {name!r} must be 1-32 letters, digits, '_', '-' or '.'"
                )
            if len(secret) < MIN_TOKEN_LEN:
                raise SettingsError(
                    f"the token of operator {name!r} is shorter than {MIN_TOKEN_LEN} characters: "
                    "give a longer one (a short token could be guessed)"
                )
            out[secret] = name
    return out


def read_token_file(path: str) -> list[str]:
    """The ``[NAME:]TOKEN`` lines of ``path`` (blank lines and ``#`` comments skipped), so that
    a token need not be on the command line, where ``ps`` shows it."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read(1024 * 1024)
    except OSError as e:
        raise SettingsError(f"token file {path}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise SettingsError(f"token file {path}: not UTF-8 text") from None
    lines = [ln.strip() for ln in text.splitlines()]
    out = [ln for ln in lines if ln and not ln.startswith("#")]
    if not out:
        raise SettingsError(f"token file {path}: no token in it")
    return out


@dataclass(slots=True)
class Settings:
    """Everything :func:`web.app.create_app` needs; plain values, no I/O."""

    zenoh: ZenohOptions = field(default_factory=lambda: ZenohOptions.for_role("client"))
    tokens: dict[str, str] = field(default_factory=dict)  # secret -> operator name
    login_token: str | None = None  # one-time token (``hsoc up``): exchanged once for a session
    stream_hz: float = 10.0  # the highest frame rate a viewer gets
    allowed_origins: tuple[str, ...] = ()  # beside the page's own origin
    session_ttl_s: float = 12 * 3600.0
    teleop_idle_s: float = 60.0  # control taken for teleop is released after this long idle
    query_timeout_s: float = 2.0  # zenoh get timeout (robots, runs daemon)
    session: object | None = None  # an open zenoh session to use instead of opening one
    trail_len: int = 3000  # trail points kept per robot
    plot_len: int = 600  # telemetry samples kept per robot for the plots
    allowed_hosts: tuple[str, ...] = ()  # Host names answered besides IP literals, localhost
    max_viewers: int = 256  # live WebSocket viewers at once

    @classmethod
    def from_env(
        cls, zenoh: ZenohOptions | None = None, tokens: Iterable[str] = (), **kw: object
    ) -> Settings:
        entries = [*tokens]
        env = os.environ.get(TOKENS_ENV)
        if env:
            entries.append(env)
        s = cls(tokens=parse_tokens(entries), **kw)  # type: ignore[arg-type]
        if zenoh is not None:
            s.zenoh = zenoh
        return s
