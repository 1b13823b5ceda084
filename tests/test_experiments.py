"""The in-process experiment harness: one run, a grid, summaries, the timing helper."""

from __future__ import annotations

from pathlib import Path

import pytest

from hsoc.bench import experiments as ex
from hsoc.bench.configs import CONFIGS
from hsoc.bench.decision import bench_cm_decision
from hsoc.bench.episode import STEP_BUDGET, run_episode
from hsoc.bench.grid import MAX_WORKERS, run_grid
from hsoc.bench.specs import make_controller, parse_spec, spec_label
from hsoc.bench.summary import ablation_table, format_table, sign_test, summarise
from hsoc.controller.cm import CoordinationModule


def test_a_run_reports_what_the_tables_need() -> None:
    r = run_episode("table3", "laser", "ideal", "blend", 0, steps_budget=300)
    for key in (
        "captures",
        "collisions",
        "steps",
        "targets_total",
        "path_length",
        "collisions_first_half",
        "collisions_second_half",
        "curve",
        "neurons",
        "steps_budget",
    ):
        assert key in r
    assert r["steps"] == 300 and r["targets_total"] == 15 and r["steps_budget"] == 300
    assert r["collisions_first_half"] + r["collisions_second_half"] == r["collisions"]
    assert 0.0 < r["path_length"] <= 300 * 0.3 * 0.1 + 1e-6
    if r["curve"]:
        assert r["curve"][-1][1:] == (r["captures"], r["collisions"])
    assert r["neurons"] == {} and r["learning"] is False


def test_runs_are_deterministic_and_seeds_jitter_the_start() -> None:
    a = run_episode("open", "sonar", "realistic", "ts", 3, steps_budget=400, trace=True)
    b = run_episode("open", "sonar", "realistic", "ts", 3, steps_budget=400, trace=True)
    c = run_episode("open", "sonar", "realistic", "ts", 0, steps_budget=400, trace=True)
    assert a["trajectory"] == b["trajectory"]
    assert a["trajectory"][0] != c["trajectory"][0]
    plain = run_episode("open", "laser", "ideal", "ts", 5, steps_budget=5, start_jitter=None)
    assert plain["path_length"] == pytest.approx(5 * 0.03)


def test_a_learning_controller_instance_carries_its_experience(tmp_path: Path) -> None:
    cm = CoordinationModule()
    first = run_episode("table2", "laser", "ideal", cm, 0, steps_budget=600)
    # it learned on the way: captures (TA, TD)
    assert first["captures"] >= 1 and first["learning"] is True
    learned = (cm.captures, cm.ta.size, cm.td.size)
    assert cm.ta.size >= 1
    run_episode("table2", "laser", "ideal", cm, 0, steps_budget=200, learning=False)
    assert (cm.captures, cm.ta.size, cm.td.size) == learned and cm.learning is False
    path = tmp_path / "s.state"
    cm.learning = True
    run_episode("table2", "laser", "ideal", cm, 0, steps_budget=50, save_state=path)
    again = run_episode("table2", "laser", "ideal", "cm", 0, steps_budget=50, state=path)
    assert again["neurons"]["TA"] >= 1
    with pytest.raises(TypeError, match="no learned state"):
        run_episode("open", "laser", "ideal", "ts", 0, steps_budget=5, save_state=path)


def test_specs_with_overrides_are_labelled() -> None:
    spec = ("cm", {"vigilance": 0.8, "credit.history": 3})
    assert spec_label(spec) == "cm[credit.history=3,vigilance=0.8]"
    assert spec_label(("cm", {"without": ["hold", "yield"]})) == "cm[without=hold+yield]"
    ctl = make_controller(spec)
    assert isinstance(ctl, CoordinationModule) and ctl.vigilance == 0.8
    r = run_episode("open", "laser", "ideal", spec, 0, steps_budget=10)
    assert r["controller"] == "cm[credit.history=3,vigilance=0.8]"


def test_a_grid_in_two_spawned_workers_matches_the_serial_one() -> None:
    kw = {"configs": [("laser", "ideal"), ("sonar", "realistic")], "steps_budget": 150}
    serial = run_grid(["table2"], ["ts", "oa"], [0], workers=1, **kw)  # type: ignore[arg-type]
    parallel = run_grid(["table2"], ["ts", "oa"], [0], workers=2, **kw)  # type: ignore[arg-type]
    strip = [{k: v for k, v in r.items() if k != "elapsed_s"} for r in serial]
    assert strip == [{k: v for k, v in r.items() if k != "elapsed_s"} for r in parallel]
    assert [r["controller"] for r in serial] == ["ts", "oa", "ts", "oa"]
    summary = summarise(serial)
    assert len(summary) == 4 and summary[0]["captures"]["median"] == 0.0
    table = format_table(summary)
    assert "table2" in table and "ideal/laser" in table
    lines = ablation_table(serial)
    assert {line["setting"] for line in lines} == {"ts", "oa"}


def test_the_grid_table_keeps_a_median_between_two_counts() -> None:
    """Over an even number of seeds the median of 0 and 1 collisions is 0.5: printed so, not
    rounded to 0 (round half to even) as it was."""
    runs = [
        {**r, "collisions": c, "collisions_first_half": c}
        for r, c in zip(
            run_grid(["open"], ["ts"], [0, 1], configs=[("laser", "ideal")], steps_budget=5),
            (0, 1),
            strict=True,
        )
    ]
    (row,) = format_table(summarise(runs)).splitlines()[2:]
    assert "0.5 [0-1]" in row and "0 [0-0]" in row


def test_the_step_budget_and_configurations_are_named_constants() -> None:
    assert 6000 <= STEP_BUDGET <= 10000
    assert set(CONFIGS) == {(g, m) for g in ("laser", "sonar") for m in ("ideal", "realistic")}
    assert MAX_WORKERS == 2


def test_decision_timing_helper_reports_microseconds() -> None:
    b = bench_cm_decision(neurons=20, decisions=50)
    assert b["neurons"] == 20.0 and b["beams"] == 361.0
    assert 0.0 < b["decision_us_median"] <= b["decision_us_p90"]
    assert b["learn_us_median"] > 0.0
    # the CM's parameters reach the module timed: the arc test off, and a bad value refused
    arc = bench_cm_decision(neurons=5, decisions=20, rounds=1, params={"without": ["arc"]})
    assert arc["decision_us_median"] > 0.0
    with pytest.raises(ValueError, match="vigilance"):
        bench_cm_decision(neurons=5, decisions=20, rounds=1, params={"vigilance": 2.0})


def test_the_harness_is_the_client_over_zenoh_number_for_number() -> None:
    """The harness drives the simulator as the client daemon's sync loop does: the learning CM
    (noisy sonar, captures, contact and monotony learning) gives the same numbers
    in process as ``hsoc client`` against a lockstep ``hsoc server sim`` in two processes."""
    from zenoh_helpers import free_port, run_client, start_server, stop

    world, ranger, model, steps = "table3", "sonar", "realistic", 1500
    port = free_port()
    args = ("--world", world, "--ranger", ranger, "--model", model, "--clock", "lockstep")
    proc = start_server(port, *args)
    # seed 1: its noise gives near misses in the first 1500 steps (seed 0's has none since OA's
    # arc_short became 100 deg); the world's own start pose, as the client's SIM_RESET keeps it
    err = ""
    try:
        b = run_client(port, "--controller", "cm", "--steps", str(steps), "--seed", "1")
    finally:
        _, err = stop(proc)
    a = run_episode(world, ranger, model, "cm", 1, steps_budget=steps, start_jitter=None)
    keys = ("captures", "collisions", "steps", "targets_total")
    # the whole client record and the server's log, should they ever differ
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}, (b, err[-3000:])
    # every decision on its own cycle's scan, and no stop timed by the wall clock
    assert b["incomplete"] == 0 and b["watchdog_stops"] == 0, b
    # it learned something on the way: captures (TA and TD)
    assert a["captures"] >= 1 and a["neurons"]["TA"] >= 1


def test_the_sign_test_pairs_runs_by_pareto() -> None:
    """A pair is A's if A has as many captures and fewer collisions (or more and no more), B's
    the reverse, else neither; p is P(at least A's wins) of a fair coin over the decided pairs."""
    pairs = [((15, 0), (15, 2)), ((15, 1), (15, 1)), ((14, 0), (15, 3)), ((15, 0), (14, 0))]
    assert sign_test(pairs) == (2, 0, 2, 0.25)  # 2 of 2: 1/4
    assert sign_test([((15, 3), (15, 0))] * 3) == (0, 3, 0, 1.0)
    assert sign_test([((15, 0), (15, 1))] * 10) == (10, 0, 0, 0.00098)  # 2**-10
    assert sign_test([]) == (0, 0, 0, 1.0)  # nothing decided: no evidence


def test_the_grid_command_runs_specs_from_the_command_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``python -m hsoc.bench.experiments grid``: worlds x configurations x specs given as text; the
    totals line sums every configuration and seed; bad specs and worlds are refused clearly."""
    argv = ["grid", "--worlds", "table2", "--spec", "ts", "--spec", 'oa:{"reach": 1.2}']
    assert ex.main([*argv, "--seeds", "10", "11", "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "table2 ts: 0/4 captured, 4 collisions, 0/4 runs complete" in out  # Table II
    assert "table2 oa[reach=1.2]: " in out
    # TS collides in every run, OA does not: run against run, OA wins all four
    assert (
        "table2 ts vs oa[reach=1.2], run against run: ts better 0, oa[reach=1.2] better 4, "
        "neither 0; sign test p = 1" in out
    )
    assert parse_spec('cm:{"monotony.steps": 100}') == ("cm", {"monotony.steps": 100})
    for bad, why in (
        ("nosuch", "unknown controller"),
        ("cm:{oops", "not JSON"),
        ("cm:[1]", "JSON object"),
    ):
        with pytest.raises(ValueError, match=why):
            parse_spec(bad)
    with pytest.raises(SystemExit):
        ex.main(["grid", "--worlds", "atlantis"])
    assert "atlantis: no such world" in capsys.readouterr().err
    for spec, why in (
        ('cm:{"monotony_step": 1}', "monotony_step"),
        ('cm:{"switch.distance": -1}', "switch.distance"),
        ('cm:{"without": ["wings"]}', "unknown part 'wings'"),
    ):
        with pytest.raises(SystemExit):
            ex.main(["grid", "--worlds", "table2", "--spec", spec])
        assert why in capsys.readouterr().err
