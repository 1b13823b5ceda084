"""``cm-paper``: Calvo & Romero's controller and nothing else, the CM with every addition off.

:class:`PaperCM` is a :class:`~controller.cm.CoordinationModule` whose parameters that switch
hsoc's additions (docs/notes/controller-history.md §3, §4, §6.3-6.20, §8) are fixed off, so what is
left is
what the seed paper describes, with the parts it leaves open (the neuron model of its ref. [7])
reconstructed as in the CM. Only those reconstructed choices are parameters; the additions
cannot be switched back on (use ``cm`` for them). Typical use::

    ctl = PaperCM()                    # or controller.registry.make("cm-paper")
    act = ctl.step(obs)                # propose (OA, TS) -> weigh (OD, TA, TD) -> add
    ctl.learn("collision", obs)        # OD; "capture": TA and TD; nothing else is an event
    ctl.save("robot1.state")           # controller.state, name "CM-paper"

What it is, in the paper's terms (section, figure; *brief* = ../shared/design/CONTROLLER.md):

- the sensors (sec. II, VI): the obstacle field is the ranger's own readings, 361 laser beams
  or 7 sonars, as sec. VI gives the RS robot "360 obstacle distance sensors" for the laser and
  7 for the sonars (``od_sensors=0``: no resampling to 50 sectors), ``o = 1 - min(d, R)/R``;
  50 target-direction and 50 target-distance sensors (``controller.fields``);
- OA (sec. III.A): innate, the obstacle sensors to a heading change -- hsoc's
  :class:`~controller.oa.ObstacleAvoidance` as first built (the corridor, the turn ramping
  up as the path closes, the freer side by the turning disks, the side kept while blocked),
  without any rule added since (the list below); "with nothing within reach it has no opinion"
  (strength 0), the brief's ``w_OA = 0`` with nothing in range;
- TS (sec. III.A): innate, the target direction sensors to a heading change
  (:class:`~controller.ts.TargetSeeking`, unchanged: it has no additions);
- OD, TA, TD (sec. III.B, Fig. 3): one :class:`~controller.networks.FuzzyNetwork` each, a
  constructive first layer (a learning event adds a neuron when no neuron matches at least
  ``vigilance``) and one output neuron over it; the neuron model is the CM's reconstruction
  (OR neurons for OD, Dice overlap for TA and TD, max-product output:
  docs/notes/controller-history.md §2);
- learning (sec. III.B: "at every collision event (t_c moments) the learning process is
  triggered" for OD, at every capture for TA and TD): ``learn("collision")`` teaches OD that the
  landscape is dangerous (value toward 1), ``learn("capture")`` teaches TA and TD that seeking
  paid off (value toward 1). Nothing else learns, and no network learns at the other's event.
  The paper is silent on which inputs: the simplest reading, the fields of the one decision
  just before the event (``history = capture_history = 1``);
- the output neuron (sec. III, Fig. 2; the brief's additive form): ``w_OA = b + y_OD``,
  ``w_TS = b + y_TA y_TD``, ``dhead = (w_OA s_OA dhead_OA + w_TS s_TS dhead_TS) / (w_OA s_OA +
  w_TS s_TS)`` with the proposals' strengths ``s`` (:func:`~controller.proposal.resolve`), no
  exponent (``contrast = 1``): equal weights untrained, the robot that "cannot balance" the
  two behaviours (sec. VII). ``b`` is the CM's 0.05: the paper gives none.

Every hsoc addition it leaves out is a part of the ``cm`` (``controller.parts``), and
``cm-paper`` has none of them (:data:`ADDITIONS_OFF`): OA's arc test, reversal test, scan memory
and turn in contact (``arc``, ``reversal``, ``memory``, ``contact-turn``), gap seeking, OA's
held turn, TS's yield, near misses, the switch, the turn guard, OA alone in contact or where OD
is silent, OD's learning in contact, monotony events, mirrored danger and the speed limiter.
Its slots are the paper's: the additive weighted output neuron with no contrast and the plain
mean on a tie (``Weighted("additive", contrast=1, tie="mean")``), one decision's credit, OD on
the raw beams (``Fields(od_sensors=0)``); and the module's own extinction and decay are 0.
"""

from __future__ import annotations

from typing import Any, ClassVar

from .base import DEFAULT_SPEED, Observation
from .cm import CoordinationModule
from .fields import DEFAULT_D_MAX, DEFAULT_REACH, N_SENSORS
from .parts import CATALOGUE, Credit, Fields, Neurons, Weighted

#: The paper's learning events: a collision (OD) and a capture (TA, TD).
PAPER_EVENTS = ("collision", "capture")

#: The parts ``cm-paper`` leaves out (the module docstring's list, ``controller.parts``): every
#: optional part; it cannot have them.
ADDITIONS_OFF: tuple[str, ...] = tuple(n for n, cls in CATALOGUE.items() if not cls.slot)

#: The inputs a paper event learns from: the one decision just before it (the paper names the
#: event's moment, t_c or t_a, and no window).
PAPER_HISTORY = 1

#: PaperCM's own parameters, in order (what its state file records and checks): the CM's
#: reconstructed choices, none of its additions.
PAPER_PARAM_NAMES = (
    "vigilance",
    "rate",
    "weight_rate",
    "v0",
    "bias",
    "history",
    "credit_decay",
    "capture_history",
    "capture_decay",
    "similarity",
    "target_similarity",
    "od_width",
    "od_sensors",
    "od_spread",
    "ta_width",
    "td_width",
    "ta_spread",
    "td_spread",
    "tnorm",
    "snorm",
    "background",
    "od_update",
    "prune_below",
    "capacity",
    "speed",
    "reach",
    "d_max",
    "n_direction",
    "n_distance",
)

#: The state-file format version ``CM-paper`` first appeared in (``controller.state``).
PAPER_SINCE = 11


class PaperCM(CoordinationModule):
    """The paper's controller: OA + TS + OD/TA/TD + the additive output neuron (module docs).

    Parameters: the CM's reconstructed choices (:data:`PAPER_PARAM_NAMES`, the same meaning and
    defaults as ``CoordinationModule``'s, except ``history = capture_history = 1`` and
    ``od_sensors = 0``); every addition is off (:data:`ADDITIONS_OFF`). ``learn`` takes the
    paper's two events only (:data:`PAPER_EVENTS`). ``introspect`` adds the counters of the
    additions that have one (all stay 0): ``turn_guards``, ``oa_reversals_kept`` and
    ``oa_memory_folded``, beside the CM's ``monotonies``, ``contacts`` and ``near_misses``.
    """

    name = "CM-paper"
    telemetry_counters: ClassVar[tuple[str, ...]] = (
        *CoordinationModule.telemetry_counters,
        "turn_guards",
        "oa_reversals_kept",
        "oa_memory_folded",
    )

    def __init__(
        self,
        vigilance: float = 0.9,
        rate: float = 0.2,
        weight_rate: float = 0.3,
        v0: float = 1.0,
        bias: float = 0.05,
        history: int = PAPER_HISTORY,
        credit_decay: float = 1.0,
        capture_history: int = PAPER_HISTORY,
        capture_decay: float = 1.0,
        similarity: str = "or_min",
        target_similarity: str = "dice",
        od_width: float = 1.0,
        od_sensors: int = 0,
        od_spread: float = 0.0,
        ta_width: float = 1.0,
        td_width: float = 1.0,
        ta_spread: float = 3.0,
        td_spread: float = 3.0,
        tnorm: str = "product",
        snorm: str = "max",
        background: float = 0.1,
        od_update: str = "move",
        prune_below: float = 0.05,
        capacity: int = 200,
        speed: float = DEFAULT_SPEED,
        reach: float = DEFAULT_REACH,
        d_max: float = DEFAULT_D_MAX,
        n_direction: int = N_SENSORS,
        n_distance: int = N_SENSORS,
    ) -> None:
        given = dict(locals())
        #: its own parameters, as given (the parts below are built from them)
        self._paper = {k: given[k] for k in PAPER_PARAM_NAMES}
        super().__init__(
            parts=[
                Weighted(form="additive", bias=bias, contrast=1.0, tie="mean"),
                Credit(history, credit_decay, capture_history, capture_decay),
                Fields(od_sensors, n_direction, n_distance, d_max),
                Neurons(
                    similarity,
                    target_similarity,
                    od_width,
                    ta_width,
                    td_width,
                    od_spread,
                    ta_spread,
                    td_spread,
                    tnorm,
                    snorm,
                    background,
                    od_update,
                ),
            ],
            vigilance=vigilance,
            rate=rate,
            weight_rate=weight_rate,
            v0=v0,
            capacity=capacity,
            prune_below=prune_below,
            decay=0.0,
            extinction=0.0,
            speed=speed,
            reach=reach,
        )

    @classmethod
    def from_flat(cls, **flat: Any) -> CoordinationModule:
        """Not for ``cm-paper``: its own parameters are its constructor's."""
        raise TypeError("PaperCM takes its own parameters (PAPER_PARAM_NAMES), not flat ones")

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Reinforce at a paper event: "collision" (OD) or "capture" (TA, TD); nothing if frozen.

        Any other event ("monotony", "near_miss": the CM's own) is refused (ValueError).
        """
        if event not in PAPER_EVENTS:
            raise ValueError(
                f"cm-paper learns at the paper's events only ({', '.join(PAPER_EVENTS)}), "
                f"not {event!r}"
            )
        super().learn(event, obs)

    def introspect(self) -> dict[str, float]:
        """The CM's numbers, and the counters of the additions that have one (all 0)."""
        return {
            **super().introspect(),
            "turn_guards": float(self.turn_guards),
            "oa_reversals_kept": float(self.oa.reversals_kept),
            "oa_memory_folded": float(self.oa.memory.folded),
        }

    def params(self) -> dict[str, Any]:
        """Its own hyper-parameters (:data:`PAPER_PARAM_NAMES`), exactly as given."""
        return dict(self._paper)
