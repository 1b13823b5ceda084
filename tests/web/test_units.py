"""The dashboard's pieces without a network: tokens, sessions, origins, series, JSON safety."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from starlette.requests import Request

from hsoc.protocol import RangeScan, Sip
from hsoc.protocol.finite import finite
from hsoc.web.auth import Auth
from hsoc.web.robot_state import RobotState, Series
from hsoc.web.settings import SettingsError, parse_tokens


def _request(headers: dict[str, str]) -> Request:
    raw = [(k.lower().encode(), v.encode()) for k, v in headers.items()]
    return Request({"type": "http", "method": "POST", "path": "/", "headers": raw})


def test_parse_tokens_names_and_refusals() -> None:
    assert parse_tokens(["alice:0123456789,bob:abcdefghij", "barebaretoken"]) == {
        "0123456789": "alice",
        "abcdefghij": "bob",
        "barebaretoken": "operator",
    }
    with pytest.raises(SettingsError, match="shorter than"):
        parse_tokens(["carol:short"])
    with pytest.raises(SettingsError, match="operator name"):
        parse_tokens(["bad name:0123456789"])


def test_tokens_sessions_and_the_one_time_login() -> None:
    a = Auth({"0123456789": "alice"}, login_token="once-only-token")
    assert a.check_token("0123456789") == "alice"
    assert a.check_token("0123456788") is None and a.check_token("") is None
    assert a.check_token("x" * 10_000) is None
    sid, name = a.login("once-only-token") or ("", "")
    assert name == "operator" and a.session(sid) == "operator"
    assert a.login("once-only-token") is None, "the one-time token works once"
    got = a.login("0123456789")
    assert got is not None and got[1] == "alice"
    assert a.login("0123456789") is not None, "configured tokens work every time"
    a.logout(sid)
    assert a.session(sid) is None
    assert a.refused == 1


def test_expired_sessions_are_gone() -> None:
    a = Auth({"0123456789": "alice"}, session_ttl_s=-1.0)
    got = a.login("0123456789")
    assert got is not None and a.session(got[0]) is None


def test_origin_check() -> None:
    a = Auth({}, allowed_origins=("https://robots.example/",))
    assert a.origin_ok(_request({"host": "127.0.0.1:8080"}))  # not a browser
    assert a.origin_ok(_request({"host": "127.0.0.1:8080", "origin": "http://127.0.0.1:8080"}))
    assert a.origin_ok(_request({"host": "x:1", "origin": "https://robots.example"}))
    assert not a.origin_ok(_request({"host": "127.0.0.1:8080", "origin": "http://evil.example"}))
    assert not a.origin_ok(_request({"host": "127.0.0.1:8080", "origin": "null"}))
    assert not a.origin_ok(_request({"host": "127.0.0.1:8080", "origin": "file://127.0.0.1:8080"}))


def test_bearer_identifies_and_a_bad_bearer_is_counted() -> None:
    a = Auth({"0123456789": "alice"})
    op = a.identify(_request({"authorization": "Bearer 0123456789"}))
    assert op is not None and op.name == "alice" and op.via == "bearer"
    assert a.identify(_request({"authorization": "Bearer nope"})) is None
    assert a.identify(_request({})) is None
    assert a.refused == 1


def test_series_since_a_cursor() -> None:
    s: Series[int] = Series(3)
    assert s.since(0) == []
    for i in range(5):
        s.append(i)
    assert s.all() == [2, 3, 4] and s.count == 5
    assert s.since(3) == [3, 4]
    assert s.since(0) == [2, 3, 4], "what fell out of the window is gone, the rest comes"
    assert s.since(5) == []


def test_finite_replaces_nan_and_infinity() -> None:
    bad: list[str] = []
    out = finite({"a": 1.0, "b": [math.inf, 2], "c": {"d": math.nan}, "e": "x"}, "", bad)
    assert out == {"a": 1.0, "b": [None, 2], "c": {"d": None}, "e": "x"}
    assert bad == [".b[0]=inf", ".c.d=nan"]
    json.dumps(out, allow_nan=False)


def test_live_frame_is_valid_json_even_with_odd_readings() -> None:
    st = RobotState("r1")
    st.on_sip(Sip(seq=3, t=0.3, x=1.0, y=2.0, th=0.5))
    ranges = np.array([1.0, np.inf, np.nan, 99.0], dtype=np.float32)
    angles = np.array([0.0, 0.1, 0.2, 0.3], dtype=np.float32)
    st.scan = RangeScan(seq=3, t=0.3, device="laser", ranges=ranges, angles=angles, max_range=8.0)
    live = json.loads(json.dumps(st.live(), allow_nan=False))
    assert live["scan"]["ranges"] == [1.0, 8.0, 8.0, 8.0]
    assert live["sip"]["seq"] == 3 and st.trail.all() == [[1.0, 2.0]]
