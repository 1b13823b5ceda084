"""A run's controller options and what its controller reports, at the edges: what the command
line and the daemon refuse, and a controller whose declarations or introspect() misbehave."""

from __future__ import annotations

import argparse
from typing import Any, ClassVar

import pytest

from hsoc.client.run_controller import (
    IntrospectError,
    RunFailed,
    controller_with_state,
    reported_values,
    telemetry_layout,
)
from hsoc.commands.common import RunChoice, run_request, wire_options
from hsoc.controller import registry


@pytest.mark.parametrize(
    ("spec", "words"),
    [
        ('blend:{"speed": NaN}', "not JSON"),
        ('blend:{"speed": 1e999}', "finite"),
        ('blend:{"speed": 18446744073709551616000}', "64 bits"),
        ('blend:{"x": "' + "y" * 9000 + '"}', "8192 bytes"),
    ],
)
def test_the_command_line_checks_options_as_the_daemon_does(spec: str, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        wire_options(registry.parse(spec)[1])


def test_a_run_from_a_learned_state_takes_only_the_planners_options() -> None:
    args = argparse.Namespace(
        robot="r1", controller='cm:{"capacity": 100, "planner.safe": 0.4}', no_reset=False,
        seed=0, steps=10, freeze=False, keep_going=False,
    )  # fmt: skip
    choice = RunChoice("cm", "gradient", None)
    assert run_request(args, choice, "op").options == {"capacity": 100, "planner.safe": 0.4}
    assert run_request(args, choice, "op", initial_state="r-1").options == {"planner.safe": 0.4}


@pytest.mark.parametrize(
    ("name", "planner", "options", "words"),
    [
        ("blend", "gradient", {"planner.radius": 1000.0}, "radius"),
        ("vfhplus", "none", {"grid": 20001}, "grid"),
        ("vfh", "none", {"sector_deg": 0.0001}, "sector_deg"),
        ("dwa", "none", {"w_samples": 10**6}, "w_samples must be 1 to 201, got 1000000"),
        ("oa", "none", {"memory_cycles": 10**7}, "memory_cycles must be 0 to 1000, got 10000000"),
        ("blend", "none", {"speed": 1e308}, "within 1e9"),
        ("blend", "none", {"oa": 1}, "AttributeError"),
        ("cm", "gradient", {"planner.safe": "far"}, "'planner.safe' must be a number"),
    ],
)
def test_options_that_would_exhaust_or_crash_are_a_bad_request(
    name: str, planner: str, options: dict[str, Any], words: str
) -> None:
    with pytest.raises(RunFailed, match=words) as e:
        controller_with_state(name, None, True, planner, options)
    assert e.value.error.field == "options"


class _Odd:
    name = "odd"
    telemetry_plots: ClassVar = {"Speed": ("speed"), "": ("x",), "Bad": ("", "a\nb", "ok")}
    telemetry_counters = ("n", "")

    def __init__(self, fail: bool = False) -> None:
        self.fail = fail

    def introspect(self) -> dict[Any, Any]:
        if self.fail:
            raise RuntimeError("broken")
        return {"speed": 0.2, "": 1.0, "a\nb": 2.0, 3: 4.0, "nan": float("nan"), "n": True}


def test_what_telemetry_cannot_carry_is_left_out() -> None:
    # a lone string is one name; empty and unprintable names go; the "" plot goes
    assert telemetry_layout(_Odd()) == ({"Speed": ["speed"], "Bad": ["ok"]}, ["n"])
    assert reported_values(_Odd()) == {"speed": 0.2}


def test_an_introspect_that_raises_is_an_introspect_error() -> None:
    with pytest.raises(IntrospectError, match="broken"):
        reported_values(_Odd(fail=True))


def test_a_misspelt_option_gets_the_nearest_name() -> None:
    with pytest.raises(TypeError, match="did you mean 'v_samples'"):
        registry.make("dwa", v_sample=3)
