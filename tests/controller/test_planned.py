"""The planning layer: a reactive controller steered along a gradient plan (controller.planned)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.bench.episode import run_episode
from hsoc.bench.specs import make_controller, parse_spec
from hsoc.controller import Action, Observation, registry
from hsoc.controller.cm import CoordinationModule
from hsoc.controller.planned import Planned


class Seeker:
    """Records the target it is shown and drives straight on."""

    name = "seeker"

    def __init__(self) -> None:
        self.shown: list[tuple[float | None, float | None]] = []

    def reset(self) -> None:
        self.shown.clear()

    def step(self, obs: Observation) -> Action:
        self.shown.append((obs.target_bearing, obs.target_distance))
        return Action(dhead=0.0, vel=0.3)

    def learn(self, event: str, obs: Observation | None = None) -> None:
        pass

    def introspect(self) -> dict[str, float]:
        return {}


def wall_scan(x_wall: float, half: float, pose: tuple[float, float, float]) -> np.ndarray:
    """Laser ranges from ``pose`` to a wall segment x = x_wall, |y| <= half."""
    angles = np.radians(np.linspace(-90.0, 90.0, 361))
    x, y, th = pose
    out = np.full(angles.size, 30.0)
    for k, a in enumerate(th + angles):
        c = math.cos(a)
        if c > 1e-9:
            t = (x_wall - x) / c
            if t > 0 and abs(y + t * math.sin(a)) <= half:
                out[k] = t
    return out


def test_the_inner_controller_sees_a_waypoint_around_a_wall_and_the_target_when_near() -> None:
    """A wall 2 m ahead between the robot and a target 5 m straight ahead: the inner
    controller is shown a waypoint off to one side of the wall, not the target's bearing 0;
    with the target near and in sight it is shown the target itself."""
    seeker = Seeker()
    ctl = Planned(seeker)
    pose = (0.0, 0.0, 0.0)
    angles = np.radians(np.linspace(-90.0, 90.0, 361)).astype(np.float32)
    obs = Observation(
        ranges=wall_scan(2.0, 1.5, pose).astype(np.float32),
        angles=angles,
        max_range=30.0,
        target_bearing=0.0,
        target_distance=5.0,
        pose=pose,
    )
    act = ctl.step(obs)
    bearing, distance = seeker.shown[-1]
    assert bearing is not None and distance is not None
    assert abs(bearing) > math.radians(20.0)  # around the wall's end, not into it
    assert distance == pytest.approx(ctl.planner.lookahead, abs=0.05)
    assert act.info["plan_m"] > 5.0 and act.info["plans"] == 1.0
    near = Observation(
        ranges=np.full(361, 30.0, dtype=np.float32),
        angles=angles,
        max_range=30.0,
        target_bearing=0.3,
        target_distance=1.0,
        pose=(3.0, 2.0, 0.0),
    )
    ctl.step(near)
    assert seeker.shown[-1] == pytest.approx((0.3, 1.0))  # near and in sight: the target
    assert (
        Planned(Seeker())
        .step(Observation(ranges=near.ranges, angles=angles, max_range=30.0, pose=None))
        .vel
        == 0.3
    )  # no pose: passed through


@pytest.mark.parametrize(("ranger", "model"), [("laser", "ideal"), ("sonar", "realistic")])
def test_the_barrier_room_is_solved_with_the_planner_where_the_cm_circles(
    ranger: str, model: str
) -> None:
    """The shipped ``trap``: a barrier between the robot and its targets. The cm alone captures
    none in 8000 steps (measured in all four configurations); steered along the gradient
    plan over the map it builds, it captures all five with at most 2 collisions (measured:
    all five in all four configurations, 0-1 collisions, in about 1,500 steps)."""
    alone = run_episode("trap", ranger, model, CoordinationModule(), 0, steps_budget=3000)
    assert alone["captures"] == 0
    r = run_episode("trap", ranger, model, "cm+gradient", 0, steps_budget=3000)
    assert r["captures"] == r["targets_total"] == 5 and r["collisions"] <= 2, r


def test_a_planner_is_named_after_the_controller() -> None:
    ctl = registry.make("cm+gradient")
    assert isinstance(ctl, Planned) and isinstance(ctl.inner, CoordinationModule)
    assert ctl.name == "CM+gradient"
    assert parse_spec('ramp+gradient:{"switch_distance": 0.5}') == (
        "ramp+gradient",
        {"switch_distance": 0.5},
    )
    built = make_controller(parse_spec('cm+gradient:{"learning": false}'))
    assert isinstance(built, Planned) and built.learning is False
    with pytest.raises(ValueError, match="does not learn"):
        make_controller(parse_spec('ramp+gradient:{"learning": false}'))
    with pytest.raises(ValueError, match="unknown planner 'astar'"):
        registry.make("cm+astar")
    with pytest.raises(ValueError, match="unknown controller"):
        parse_spec("nosuch+gradient")


def test_the_client_takes_a_planned_controller_by_name() -> None:
    from hsoc.cli import build_parser

    args = build_parser().parse_args(["client", "--controller", "cm+gradient"])
    assert args.controller == "cm+gradient"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["client", "--controller", "cm+astar"])


def test_the_planning_layer_takes_its_settings_from_a_spec() -> None:
    ctl = make_controller(
        parse_spec('cm+gradient:{"planner.safe": 0.5, "planner.recovery": false}')
    )
    assert isinstance(ctl, Planned) and ctl.planner.safe == 0.5 and ctl.recovery is None
    assert registry.make("cm+gradient").recovery is not None  # type: ignore[attr-defined]
    with pytest.raises(TypeError, match=r"unknown planner setting.*safty"):
        registry.make("cm+gradient", **{"planner.safty": 0.5})
    with pytest.raises(TypeError, match=r"no planner for planner\.safe"):
        registry.make("cm", **{"planner.safe": 0.5})


def test_the_command_line_takes_the_planner_as_an_option_or_a_suffix() -> None:
    from hsoc.cli import build_parser
    from hsoc.commands.common import controller_and_planner as _controller_and_planner

    def pick(*argv: str) -> tuple[str, str]:
        return _controller_and_planner(build_parser().parse_args(["client", *argv]))

    assert pick("--controller", "cm") == ("cm", "none")
    assert pick("--controller", "cm", "--planner", "gradient") == ("cm", "gradient")
    assert pick("--controller", "cm+gradient") == ("cm", "gradient")
    assert pick("--controller", "cm+gradient", "--planner", "gradient") == ("cm", "gradient")
    with pytest.raises(ValueError, match="disagree"):
        pick("--controller", "cm+gradient", "--planner", "none")
    up = build_parser().parse_args(["up", "--planner", "gradient"])
    assert _controller_and_planner(up) == ("cm", "gradient")
    with pytest.raises(SystemExit):
        build_parser().parse_args(["client", "--planner", "astar"])


def test_a_known_map_seeds_the_grid_so_the_first_plan_goes_around_what_it_has_not_seen() -> None:
    """``trap``: a barrier between the start and the first target. With no scan yet (nothing
    in range), the unseeded layer plans straight through the barrier; seeded with the world's
    map it plans around it from the first cycle, and again after a reset (each run)."""
    from hsoc.server.sim import load_world

    w = load_world("trap")
    x, y, th = w.robot_start
    tx, ty = w.targets[0]
    blind = Observation(
        ranges=np.full(181, np.inf, dtype=np.float32),
        angles=np.radians(np.linspace(-90.0, 90.0, 181)).astype(np.float32),
        max_range=8.0,
        target_bearing=math.atan2(ty - y, tx - x) - th,
        target_distance=math.dist((x, y), (tx, ty)),
        pose=(x, y, th),
    )
    straight = math.dist((x, y), (tx, ty))
    plain = Planned(Seeker())
    assert plain.step(blind).info["plan_m"] == pytest.approx(straight, abs=0.05)
    seeded = Planned(Seeker())
    seeded.seed_map(w.segments)
    for _ in range(2):
        assert seeded.step(blind).info["plan_m"] > straight + 1.0
        seeded.reset()


def test_the_command_line_loads_a_map_only_for_a_planner() -> None:
    from hsoc.cli import build_parser
    from hsoc.commands.common import map_arg as _known_map

    args = build_parser().parse_args(["client", "--planner", "gradient", "--map", "trap"])
    assert _known_map(args, "gradient").shape[1] == 4
    with pytest.raises(ValueError, match="add --planner gradient"):
        _known_map(build_parser().parse_args(["client", "--map", "trap"]), "none")
    with pytest.raises(ValueError, match="--map: "):
        _known_map(build_parser().parse_args(["client", "--map", "/no/such.toml"]), "gradient")


def test_a_saved_module_loads_under_a_planned_spec(tmp_path: object) -> None:
    """A trained arm of ``cm+gradient`` (bench navigate --train) starts from a state file: the
    saved module, steered by the spec's planner and its settings."""
    path = f"{tmp_path}/cm.state"
    registry.make("cm+gradient").save(path)  # type: ignore[attr-defined]
    spec = parse_spec('cm+gradient:{"planner.recovery": false}')
    ctl = make_controller(spec, state=path)
    assert isinstance(ctl, Planned) and isinstance(ctl.inner, CoordinationModule)
    assert ctl.recovery is None
    assert isinstance(make_controller("cm", state=path), CoordinationModule)
    with pytest.raises(TypeError, match="true or false"):
        registry.make("cm+gradient", **{"planner.recovery": "no"})
