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
  :class:`~controller.innate.ObstacleAvoidance` as first built (the corridor, the turn ramping
  up as the path closes, the freer side by the turning disks, the side kept while blocked),
  without any rule added since (the list below); "with nothing within reach it has no opinion"
  (strength 0), the brief's ``w_OA = 0`` with nothing in range;
- TS (sec. III.A): innate, the target direction sensors to a heading change
  (:class:`~controller.innate.TargetSeeking`, unchanged: it has no additions);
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
  w_TS s_TS)`` with the proposals' strengths ``s`` (:func:`~controller.innate.resolve`), no
  exponent (``contrast = 1``): equal weights untrained, the robot that "cannot balance" the
  two behaviours (sec. VII). ``b`` is the CM's 0.05: the paper gives none.

Every hsoc addition it leaves out, with the ``CoordinationModule`` parameter that does so:

- monotony events (``monotony_steps = 0``) and their extinction of OD
  (``monotony_extinction`` moot);
- OD's learning in every cycle of contact (``contact_learning = False``);
- near misses, the virtual bumper (``near_miss = 0``);
- mirrored danger (``od_mirror = False``);
- extinction at the opposite event, OD at a capture and TA/TD at a collision
  (``extinction = 0``), and the slow decay (``decay = 0``);
- the gated output neuron and its contrast (``output = "additive"``, ``contrast = 1``);
- OA's turn on a tie (``tie_break = "mean"``) and in contact (``contact_reflex = False``);
- TS yielding its side when the target is behind (``behind_yield = 180``,
  ``behind_yield_cycles = 0``);
- the turn guard (``turn_guard_cycles = 0``; ``turn_guard_gap`` moot);
- OA's held turn (``oa_hold = 0``) and OA's reflex where OD is silent (``oa_reflex = 0``);
- OA's arc test (``oa_arc_sides = False``; ``oa_arc_short`` moot, 0), its reversal test
  (``oa_reversal = False``) and its scan memory (``oa_memory = 0``);
- OA's turn in contact where the ranger sees nothing (``ObstacleAvoidance(contact_turn=False)``,
  docs/notes/controller-history.md §8);
- the 50-sector pool for OD (``od_sensors = 0``, above).
"""

from __future__ import annotations

from typing import Any

from .base import Observation
from .cm import CoordinationModule
from .fields import DEFAULT_D_MAX, DEFAULT_REACH, N_SENSORS
from .innate import DEFAULT_SPEED, ObstacleAvoidance

#: The paper's learning events: a collision (OD) and a capture (TA, TD).
PAPER_EVENTS = ("collision", "capture")

#: The CoordinationModule parameters that switch hsoc's additions off (the module docstring's
#: list), fixed: ``cm-paper`` cannot have them on.
ADDITIONS_OFF: dict[str, Any] = {
    "monotony_steps": 0,
    "monotony_extinction": "match",
    "contact_learning": False,
    "near_miss": 0.0,
    "od_mirror": False,
    "extinction": 0.0,
    "decay": 0.0,
    "output": "additive",
    "contrast": 1.0,
    "tie_break": "mean",
    "contact_reflex": False,
    "behind_yield": 180.0,
    "behind_yield_cycles": 0,
    "turn_guard_cycles": 0,
    "turn_guard_gap": 5.0,
    "oa_hold": 0,
    "oa_reflex": 0.0,
    "oa_arc_sides": False,
    "oa_arc_short": 0.0,
    "oa_reversal": False,
    "oa_memory": 0,
    "seek": "target",
    "limiter": False,
    "switch_distance": 0.45,
    "switch_span": 0.5,
}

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
        super().__init__(
            vigilance=vigilance,
            rate=rate,
            weight_rate=weight_rate,
            v0=v0,
            bias=bias,
            history=history,
            credit_decay=credit_decay,
            capture_history=capture_history,
            capture_decay=capture_decay,
            similarity=similarity,
            target_similarity=target_similarity,
            od_width=od_width,
            od_sensors=od_sensors,
            od_spread=od_spread,
            ta_width=ta_width,
            td_width=td_width,
            ta_spread=ta_spread,
            td_spread=td_spread,
            tnorm=tnorm,
            snorm=snorm,
            background=background,
            od_update=od_update,
            prune_below=prune_below,
            capacity=capacity,
            speed=speed,
            reach=reach,
            d_max=d_max,
            n_direction=n_direction,
            n_distance=n_distance,
            **ADDITIONS_OFF,
        )
        # the innate OA as first built: no arc test, reversal test or scan memory (off above),
        # and no turn in contact where the ranger sees nothing
        self.oa = ObstacleAvoidance(
            speed=self.speed,
            reach=self.reach,
            arc_sides=False,
            memory_cycles=0,
            reversal=False,
            contact_turn=False,
        )
        self.reset()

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
        return {k: getattr(self, k) for k in PAPER_PARAM_NAMES}
