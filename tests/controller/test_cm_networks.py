"""The CM's neuro-fuzzy networks: constructive first layer, OR output neuron, learning rules."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hsoc.controller.fields import target_direction_field
from hsoc.controller.networks import SIMILARITIES, FuzzyNetwork, spread_kernel

N = 50


def field(*hot: tuple[int, float]) -> np.ndarray:
    x = np.zeros(N)
    for k, v in hot:
        x[k] = v
    return x


def test_a_learning_event_adds_a_neuron_when_nothing_matches() -> None:
    net = FuzzyNetwork("OD", N, similarity="or_min", vigilance=0.9)
    assert net.size == 0 and net.output(field((25, 1.0))) == 0.0
    assert net.reinforce([field((25, 0.95))], [1.0]) == 1
    assert net.size == 1
    assert net.weights[0] == 1.0  # v = y + v0 c (1 - y) with y = 0, v0 = c = 1
    np.testing.assert_array_equal(net.prototypes[0], field((25, 0.95)))
    # something close elsewhere: no sector in common above the vigilance -> a second neuron
    assert net.reinforce([field((5, 0.95))], [1.0]) == 1
    assert net.size == 2


def test_a_good_match_adapts_the_winner_instead() -> None:
    net = FuzzyNetwork("OD", N, similarity="or_min", vigilance=0.9, rate=0.5, weight_rate=0.5)
    net.reinforce([field((25, 0.95))], [0.5])  # a new neuron of value 0.5
    assert net.weights[0] == pytest.approx(0.5)
    assert net.reinforce([field((25, 0.95), (26, 0.9))], [1.0]) == 0
    assert net.size == 1
    assert net.weights[0] == pytest.approx(0.75)  # 0.5 + 0.5 * (1 - 0.5)
    assert net.prototypes[0, 26] == pytest.approx(0.45)  # moved half-way toward the input
    assert net.wins[0] == 2


@pytest.mark.parametrize("vigilance", [0.5, 0.8, 0.95])
def test_vigilance_decides_between_adapting_and_adding(vigilance: float) -> None:
    net = FuzzyNetwork("TA", N, similarity="dice", spread=3.0, circular=True, vigilance=vigilance)
    net.reinforce([target_direction_field(0.0)], [1.0])
    x = target_direction_field(0.25)
    z = float(net.match(net.prepare(x))[0])
    assert 0.0 < z < 1.0
    added = net.reinforce([x], [1.0])
    assert added == (1 if z < vigilance else 0)


@pytest.mark.parametrize("similarity", SIMILARITIES)
def test_matching_degrees_are_in_the_unit_interval(similarity: str) -> None:
    rng = np.random.default_rng(1)
    net = FuzzyNetwork("X", N, similarity=similarity, width=0.5)
    net.load(rng.random((30, N)), rng.random(30), np.ones(30, dtype=np.int64))
    for _ in range(20):
        z = net.match(net.prepare(rng.random(N)))
        assert z.shape == (30,) and np.all(z >= 0.0) and np.all(z <= 1.0)


@pytest.mark.parametrize("similarity", ["gaussian", "l1", "dice", "inclusion"])
def test_a_prototype_matches_itself_fully(similarity: str) -> None:
    net = FuzzyNetwork("X", N, similarity=similarity)
    x = np.linspace(0.0, 1.0, N)
    net.reinforce([x], [1.0])
    assert net.match(net.prepare(x))[0] == pytest.approx(1.0)


def test_or_min_match_is_the_closest_shared_obstacle() -> None:
    """OD's default: ``max_k min(x_k, r_k)``, how close something is where it was dangerous."""
    net = FuzzyNetwork("OD", N, similarity="or_min")
    net.reinforce([field((20, 1.0), (21, 1.0))], [1.0])
    assert net.output(field((21, 0.6))) == pytest.approx(0.6)
    assert net.output(field((40, 0.9))) == 0.0


def test_empty_fields_carry_no_pattern_and_match_nothing() -> None:
    for sim in ("dice", "or_min", "inclusion"):
        net = FuzzyNetwork("TA", N, similarity=sim)
        assert net.reinforce([np.zeros(N)], [1.0]) == 0 and net.size == 0
        net.reinforce([field((3, 1.0))], [1.0])
        assert net.output(np.zeros(N)) == 0.0


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            arrays(np.float64, N, elements=st.floats(0.0, 1.0)),
            st.floats(0.0, 1.0),
            st.sampled_from([0.0, 1.0]),
            st.floats(0.0, 1.0),
        ),
        min_size=1,
        max_size=25,
    ),
    st.sampled_from(["max", "probsum", "cog"]),
)
def test_weights_stay_bounded_and_the_layer_within_capacity(
    events: list[tuple[np.ndarray, float, float, float]], snorm: str
) -> None:
    net = FuzzyNetwork("OD", N, similarity="or_min", snorm=snorm, capacity=8, vigilance=0.7)
    for x, credit, target, strength in events:
        net.reinforce([x], [credit], target, strength)
        m = net.size
        assert m <= 8
        assert np.all(net.weights[:m] >= 0.0) and np.all(net.weights[:m] <= 1.0)
        y = net.output(x)
        assert 0.0 <= y <= 1.0


def test_the_opposite_event_lowers_the_value_and_prunes() -> None:
    net = FuzzyNetwork("OD", N, similarity="or_min", weight_rate=0.5, prune_below=0.2)
    x = field((25, 1.0))
    net.reinforce([x], [1.0])
    net.reinforce([x], [1.0], target=0.0, strength=0.5)  # 1 - 0.5*0.5 = 0.75
    assert net.weights[0] == pytest.approx(0.75)
    for _ in range(10):
        net.reinforce([x], [1.0], target=0.0)
    assert net.size == 0  # fell under prune_below: removed


def test_centre_of_gravity_output_learns_safe_neurons() -> None:
    net = FuzzyNetwork("OD", N, similarity="or_min", snorm="cog", background=0.1, vigilance=0.9)
    danger, safe = field((25, 1.0)), field((5, 1.0))
    net.reinforce([danger], [1.0], 1.0)
    assert net.output(danger) == pytest.approx(1.0 / 1.1)
    net.reinforce([safe], [1.0], 0.0)  # a neuron of value 0: kept, not pruned
    assert net.size == 2 and net.weights[1] == 0.0
    assert net.output(safe) == 0.0
    assert net.output(field((25, 1.0), (5, 1.0))) == pytest.approx(1.0 / 2.1)


def test_a_full_layer_replaces_its_weakest_neuron() -> None:
    net = FuzzyNetwork("OD", N, similarity="or_min", capacity=2, vigilance=0.99)
    net.reinforce([field((1, 1.0))], [1.0])
    net.reinforce([field((10, 1.0))], [0.4])
    net.reinforce([field((30, 1.0))], [1.0])
    assert net.size == 2
    assert net.prototypes[1, 30] == 1.0  # the 0.4 neuron was replaced


def test_spread_kernel_is_row_stochastic_and_circular() -> None:
    k = spread_kernel(N, 3.0, circular=True)
    assert k is not None
    np.testing.assert_allclose(k.sum(axis=1), 1.0)
    assert k[0, N - 1] > 0.0 and k[0, N - 4] == 0.0
    straight = spread_kernel(N, 3.0, circular=False)
    assert straight is not None and straight[0, N - 1] == 0.0
    assert spread_kernel(N, 0.0, circular=True) is None


def test_the_field_width_is_fixed_by_the_first_input() -> None:
    net = FuzzyNetwork("OD")
    net.output(np.zeros(7))
    assert net.n_inputs == 7
    with pytest.raises(ValueError, match="reads 7 sensors"):
        net.output(np.zeros(361))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"similarity": "cosine"},
        {"tnorm": "lukasiewicz"},
        {"snorm": "sum"},
        {"vigilance": 1.5},
        {"width": 0.0},
        {"capacity": 0},
        {"background": 0.0},
        {"update": "swap"},
    ],
)
def test_bad_parameters_are_refused(kwargs: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        FuzzyNetwork("X", N, **kwargs)  # type: ignore[arg-type]


def test_load_validates_and_round_trips() -> None:
    rng = np.random.default_rng(0)
    net = FuzzyNetwork("OD", N)
    p, w, c = rng.random((5, N)), rng.random(5), np.arange(5, dtype=np.int64)
    net.load(p, w, c)
    for a, b in zip(net.state(), (p, w, c), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError):
        net.load(p, w * 2.0, c)
    with pytest.raises(ValueError):
        net.load(p[:, :7], w, c)


def test_extinction_weakens_the_neuron_that_fires_even_on_a_partial_match() -> None:
    """A wall met at contact (proximity 0.9) matches the same wall 0.75 m away (0.5) to 0.5:
    below the vigilance, so learning "harmless" there adds a neuron a max output ignores;
    ``extinguish`` weakens the danger neuron itself, by ``weight_rate * step * z``."""
    net = FuzzyNetwork("OD", N, similarity="or_min", vigilance=0.9, weight_rate=0.5)
    net.reinforce([field((24, 0.9), (25, 0.9))], [1.0])
    net.reinforce([field((5, 0.9))], [1.0])  # another danger, elsewhere
    far = field((24, 0.5), (25, 0.5))
    assert net.output(far) == pytest.approx(0.5)
    net.reinforce([far], [1.0], 0.0, 0.3)  # the ordinary rule: no effect on y
    assert net.output(far) == pytest.approx(0.5)
    assert net.extinguish(far, 0.3)
    assert net.weights[0] == pytest.approx(1.0 - 0.5 * 0.3 * 0.5)  # the firing neuron only
    assert net.weights[1] == 1.0
    assert net.output(far) < 0.5
    for _ in range(200):
        net.extinguish(far, 1.0)
    assert net.size <= 2 and net.output(field((5, 0.9))) == pytest.approx(0.9)  # pruned, kept
    assert not net.extinguish(field(), 1.0)  # an empty field carries no pattern
    assert not FuzzyNetwork("OD", N).extinguish(far, 1.0)  # nothing learned yet
