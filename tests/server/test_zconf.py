"""The zenoh options every process shares: modes, credentials, config files, clear refusals."""

from __future__ import annotations

import argparse
import json
import socket
import time
from pathlib import Path

import pytest

from hsoc.protocol.zconf import (
    ENV_PASSWORD,
    ENV_USER,
    ZenohOptions,
    add_zenoh_args,
    make_config,
    open_session,
)
from hsoc.router import add_router_args, describe


def _args(*argv: str, router: bool = False) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    if router:
        add_router_args(p)
    else:
        add_zenoh_args(p)
    return p.parse_args(argv)


def _get(conf: object, key: str) -> object:
    return json.loads(conf.get_json(key))  # type: ignore[attr-defined]


def test_client_mode_never_listens_and_needs_a_router() -> None:
    opts = ZenohOptions.from_args(_args("--zenoh-mode", "client", "--connect", "tcp/h:1"), "server")
    assert (opts.mode, opts.listen, opts.connect) == ("client", [], ["tcp/h:1"])
    conf = make_config(opts)
    assert _get(conf, "mode") == "client"
    with pytest.raises(SystemExit, match="needs --connect"):
        ZenohOptions.from_args(_args("--zenoh-mode", "client"), "server")
    with pytest.raises(SystemExit, match="cannot --listen"):
        ZenohOptions.from_args(
            _args("--zenoh-mode", "client", "--connect", "tcp/h:1", "--listen", "tcp/h:2"),
            "client",
        )


def test_credentials_from_flags_or_environment_and_never_half(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv(ENV_USER, raising=False)
    monkeypatch.delenv(ENV_PASSWORD, raising=False)
    conf = make_config(ZenohOptions.from_args(_args("--user", "u", "--password", "p"), "client"))
    assert _get(conf, "transport/auth/usrpwd/user") == "u"
    assert _get(conf, "transport/auth/usrpwd/password") == "p"
    with pytest.raises(SystemExit, match="both a user and a password"):
        ZenohOptions.from_args(_args("--user", "u"), "client")
    monkeypatch.setenv(ENV_USER, "envu")
    monkeypatch.setenv(ENV_PASSWORD, "envp")
    opts = ZenohOptions.from_args(_args(), "client")
    assert (opts.user, opts.password) == ("envu", "envp")


def test_a_config_file_keeps_its_endpoints_unless_flags_override(tmp_path: Path) -> None:
    f = tmp_path / "z.json5"
    f.write_text(
        '{mode: "client", connect: {endpoints: ["tcp/10.0.0.1:7447"]},'
        " scouting: {multicast: {enabled: false}}}"
    )
    conf = make_config(ZenohOptions.from_args(_args("--zenoh-config", str(f)), "server"))
    assert _get(conf, "connect/endpoints") == ["tcp/10.0.0.1:7447"]
    assert _get(conf, "mode") == "client"
    conf = make_config(
        ZenohOptions.from_args(
            _args("--zenoh-config", str(f), "--connect", "tcp/10.0.0.2:7447"), "server"
        )
    )
    assert _get(conf, "connect/endpoints") == ["tcp/10.0.0.2:7447"]


def test_router_security_files_are_checked_with_their_names(tmp_path: Path) -> None:
    users = tmp_path / "users.txt"
    users.write_text("a:b\n")
    acl = tmp_path / "acl.json5"
    acl.write_text('{enabled: true, default_permission: "deny"}')
    args = _args("--credentials", str(users), "--acl", str(acl), router=True)
    conf = make_config(ZenohOptions.from_args(args, "router"))
    assert _get(conf, "mode") == "router"
    assert _get(conf, "transport/auth/usrpwd/dictionary_file") == str(users.resolve())
    assert _get(conf, "access_control/default_permission") == "deny"
    with pytest.raises(SystemExit, match="does not exist"):
        ZenohOptions.from_args(_args("--credentials", str(tmp_path / "no"), router=True), "router")
    acl.write_text("{enabled: maybe")
    with pytest.raises(SystemExit, match=r"ACL file .*acl\.json5 is not valid"):
        make_config(ZenohOptions.from_args(_args("--acl", str(acl), router=True), "router"))
    with pytest.raises(SystemExit, match="both --tls-cert and --tls-key"):
        ZenohOptions.from_args(_args("--tls-cert", str(users), router=True), "router")


def test_router_describes_what_is_linked_to_it() -> None:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    ep = f"tcp/127.0.0.1:{port}"
    router = open_session(ZenohOptions(mode="router", listen=[ep]))
    others = []
    try:
        others = [
            open_session(ZenohOptions(mode="client", connect=[ep])),
            open_session(ZenohOptions(mode="peer", connect=[ep])),
        ]
        deadline = time.monotonic() + 5
        while "1 client(s), 1 peer(s)" not in describe(router):
            assert time.monotonic() < deadline, describe(router)
            time.sleep(0.02)
        assert describe(router).startswith(f"zid {router.zid()}")
    finally:
        for s in others:
            s.close()
        router.close()
