"""A few thousand fuzz inputs in the default suite; the million-input run is
``python -m tests.fuzz.run_parsers`` (see that module)."""

from __future__ import annotations

from fuzz.run_parsers import main, report, run  # tests/ is on sys.path (conftest.py)


def test_fuzz_smoke() -> None:
    res = run(inputs=3000, seed=12345)
    assert res.ok, report(res, 12345)
    assert res.inputs == 3000
    assert res.oracle_frames > 0 and res.lost_unexplained == 0
    assert sum(res.kinds.values()) == 3000


def test_cli(capsys: object) -> None:
    assert main(["--inputs", "200", "--seed", "7", "--progress", "0"]) == 0
