"""The coordination module's neuro-fuzzy networks: a constructive fuzzy layer and one OR neuron.

Calvo & Romero (section III.B, Fig. 3): each of OD, TA and TD has "two layers of fuzzy neurons";
the first is *constructive* ("as the network learns some neurons are added"), each of its neurons
connected to every sensor of the network's field; the second is one neuron connected to every
first-layer neuron. CONTROLLER.md reconstructs the rest, and every reconstructed choice is a
parameter of :class:`FuzzyNetwork` (defaults chosen in docs/CONTROLLER.md):

1. *matching* (layer 1): neuron ``m`` with prototype ``r_m`` matches an input ``x`` (shape (n,),
   values in [0, 1]) to a degree ``z_m`` in [0, 1] (``similarity``):

   - ``"or_min"`` / ``"or_product"``: ``z_m = max_k T(x_k, r_mk)`` with T = min / product,
     Pedrycz's OR neuron (Gomide & Pedrycz, the paper's ref. [14]): "how strongly is something
     present where the prototype had it" -- for OD, how close an obstacle is in a direction
     where one was close before a collision; computed on a column-per-neuron copy of the
     prototypes, so the reduction runs over contiguous memory;
   - ``"dice"``: ``z_m = 2 x.r_m / (|x|^2 + |r_m|^2)``, the Dice/Sorensen overlap of two
     activity profiles; it does not depend on how many sensors are silent, which matters for the
     sparse target codes: there a per-sensor mean (gaussian, l1) is near 1 for *any* two codes,
     since 48 of 50 sensors are 0 in both (CONTROLLER.md's warning);
   - ``"inclusion"``: ``z_m = min(1, x.r_m / |r_m|^2)``, "the prototype is contained in x";
   - ``"gaussian"``: ``z_m = exp(-mean_k (x_k - r_mk)^2 / width^2)`` via ``|r|^2 - 2 r.x +
     |x|^2`` (a matrix-vector product);
   - ``"l1"``: ``z_m = max(0, 1 - mean_k |x_k - r_mk| / width)``, CONTROLLER.md's fuzzy
     equality aggregated by a mean;

   dice, inclusion and the OR forms are raised to ``1 / width`` (1: as is). An empty input (no
   target, nothing in reach) matches nothing. ``spread`` > 0 first blurs the input with a
   triangular kernel of that half-width (in sensors; ``circular`` for the all-round direction
   field) so that the two-hot direction and distance codes generalise to neighbouring
   bearings/distances: without it two bearings one sensor spacing (7.2 deg) apart do not match;
2. *output* (layer 2): ``y = S_m T(v_m, z_m)`` with the t-norm ``T`` (``"product"`` or
   ``"min"``) and the s-norm ``S`` (``"max"``, ``"probsum"`` = 1 - prod(1 - .), or ``"cog"``,
   the membership-weighted mean of the values with a silent background neuron); 0 with no
   neurons;
3. *learning* at an event (:meth:`FuzzyNetwork.reinforce`), for each recent input ``x_h`` with a
   step ``c = strength * credit_h`` toward a target value ``t`` (1 at the network's own event,
   0 at the opposite one: extinction): the best match ``m*``; if it matches at least
   ``vigilance``, ``r_m* += rate c (x_h - r_m*)`` (``update="art"``: toward ``min(x_h, r_m*)``)
   and ``v_m* += weight_rate c (t - v_m*)``; otherwise a new neuron ``r = x_h`` whose value
   starts from the network's current output ``y``: ``v = y + v0 c (t - y)``. The layer never
   grows past ``capacity``: a new neuron then replaces the least useful one. Max/probsum
   networks drop neurons whose value falls under ``prune_below`` (such a neuron can hardly raise
   the output); values stay in [0, 1].

Hyper-parameters never change by learning; the learned state is ``prototypes`` (m, n),
``weights`` (m,) and ``wins`` (m,) (events each neuron was created or adapted at). Storage is
preallocated at ``capacity`` rows so the hot path never allocates per neuron.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from . import kernels

SIMILARITIES = ("gaussian", "l1", "dice", "inclusion", "or_product", "or_min")
UPDATES = ("move", "art")
TNORMS = ("product", "min")
SNORMS = ("max", "probsum", "cog")


def _norm2(r: np.ndarray) -> float:
    """``|r|^2``, always computed the same way (the cache must not depend on the path taken)."""
    return float(r @ r)


def spread_kernel(n: int, half_width: float, circular: bool) -> np.ndarray | None:
    """A row-stochastic (n, n) triangular blurring matrix, or None for ``half_width`` <= 0.

    Row ``k`` spreads sensor ``k``'s activity over its neighbours ``j`` with weight
    ``max(0, 1 - |k - j| / (half_width + 1))`` (distance around the circle if ``circular``),
    normalised so a field's total activity is kept.
    """
    if half_width <= 0.0:
        return None
    idx = np.arange(n)
    d = np.abs(idx[:, None] - idx[None, :]).astype(np.float64)
    if circular:
        d = np.minimum(d, n - d)
    k = np.maximum(0.0, 1.0 - d / (half_width + 1.0))
    return np.ascontiguousarray(k / k.sum(axis=1, keepdims=True))


class FuzzyNetwork:
    """One CM network (OD, TA or TD): see the module docstring for the model.

    ``n_inputs`` may be None: the width of the first input seen fixes it (the obstacle field has
    7, 50 or 361 sensors depending on the ranger).
    """

    def __init__(
        self,
        name: str,
        n_inputs: int | None = None,
        vigilance: float = 0.9,
        rate: float = 0.2,
        weight_rate: float = 0.2,
        v0: float = 1.0,
        width: float = 1.0,
        similarity: str = "gaussian",
        tnorm: str = "product",
        snorm: str = "max",
        spread: float = 0.0,
        circular: bool = False,
        capacity: int = 200,
        prune_below: float = 0.05,
        background: float = 0.1,
        update: str = "move",
    ) -> None:
        if similarity not in SIMILARITIES:
            raise ValueError(f"{name}: similarity must be in {SIMILARITIES}, got {similarity!r}")
        if update not in UPDATES:
            raise ValueError(f"{name}: update must be one of {UPDATES}, got {update!r}")
        if tnorm not in TNORMS:
            raise ValueError(f"{name}: tnorm must be one of {TNORMS}, got {tnorm!r}")
        if snorm not in SNORMS:
            raise ValueError(f"{name}: snorm must be one of {SNORMS}, got {snorm!r}")
        for key, val in (
            ("vigilance", vigilance),
            ("rate", rate),
            ("weight_rate", weight_rate),
            ("v0", v0),
            ("prune_below", prune_below),
        ):
            if not 0.0 <= val <= 1.0:
                raise ValueError(f"{name}: {key} must be in [0, 1], got {val!r}")
        if width <= 0.0 or not math.isfinite(width):
            raise ValueError(f"{name}: width must be > 0, got {width!r}")
        if background <= 0.0 or not math.isfinite(background):
            raise ValueError(f"{name}: background must be > 0, got {background!r}")
        if capacity < 1:
            raise ValueError(f"{name}: capacity must be >= 1, got {capacity!r}")
        self.name = name
        self.vigilance = float(vigilance)
        self.rate = float(rate)
        self.weight_rate = float(weight_rate)
        self.v0 = float(v0)
        self.width = float(width)
        self.similarity = similarity
        self.tnorm = tnorm
        self.snorm = snorm
        self.spread = float(spread)
        self.circular = bool(circular)
        self.capacity = int(capacity)
        self.background = float(background)
        self.update = update
        self.prune_below = float(prune_below)
        self._inv_w2 = 1.0 / (self.width * self.width)
        self.n_inputs: int | None = None
        self.size = 0
        self.prototypes = np.zeros((0, 0))
        self.weights = np.zeros(0)
        self.wins = np.zeros(0, dtype=np.int64)
        self._sq = np.zeros(0)  # |r_m|^2, cached for the gaussian, dice and inclusion matches
        self._scratch = np.zeros((0, 0))
        self._proto_t = np.zeros((0, 0))
        self._kernel: np.ndarray | None = None
        if n_inputs is not None:
            self.set_inputs(n_inputs)

    # ------------------------------------------------------------ structure

    def set_inputs(self, n: int) -> None:
        """Fix the input width (once): allocate ``capacity`` rows of storage."""
        if self.n_inputs is not None:
            if n != self.n_inputs:
                raise ValueError(
                    f"{self.name}: the network reads {self.n_inputs} sensors, got a field of {n}"
                )
            return
        if n < 1:
            raise ValueError(f"{self.name}: a field needs at least one sensor, got {n}")
        self.n_inputs = n
        self.prototypes = np.zeros((self.capacity, n))
        self.weights = np.zeros(self.capacity)
        self.wins = np.zeros(self.capacity, dtype=np.int64)
        self._sq = np.zeros(self.capacity)
        # the prototypes again, one column per neuron: the elementwise t-norms then reduce along
        # contiguous memory (3x faster than a row-wise max over 50 sensors)
        self._proto_t = np.zeros((n, self.capacity))
        self._scratch = np.zeros((n, self.capacity))
        self._kernel = spread_kernel(n, self.spread, self.circular)

    def load(self, prototypes: np.ndarray, weights: np.ndarray, wins: np.ndarray) -> None:
        """Replace the learned state (m neurons) with copies of the given arrays."""
        m = weights.shape[0]
        if prototypes.ndim != 2 or prototypes.shape[0] != m or wins.shape != (m,):
            raise ValueError(f"{self.name}: inconsistent shapes {prototypes.shape}, {wins.shape}")
        if m > self.capacity:
            raise ValueError(f"{self.name}: {m} neurons exceed the capacity {self.capacity}")
        if not (np.isfinite(prototypes).all() and np.isfinite(weights).all()):
            raise ValueError(f"{self.name}: prototypes and weights must be finite")
        if m and (weights.min() < 0.0 or weights.max() > 1.0 or wins.min() < 0):
            raise ValueError(f"{self.name}: weights must be in [0, 1] and wins >= 0")
        if m or prototypes.shape[1]:
            self.set_inputs(int(prototypes.shape[1]))
        self.size = m
        if m:
            self.prototypes[:m] = prototypes
            self.weights[:m] = weights
            self.wins[:m] = wins
            for i in range(m):  # exactly as learning computes it, so a loaded module acts the same
                self._sq[i] = _norm2(self.prototypes[i])
            self._proto_t[:, :m] = self.prototypes[:m].T

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of the learned state: prototypes (m, n), weights (m,), wins (m,)."""
        m = self.size
        n = self.n_inputs or 0
        return (
            self.prototypes[:m].reshape(m, n).copy(),
            self.weights[:m].copy(),
            self.wins[:m].copy(),
        )

    # ------------------------------------------------------------ hot path

    def prepare(self, x: np.ndarray) -> np.ndarray:
        """The input as layer 1 sees it: the field, blurred by ``spread`` if set. Shape (n,)."""
        if self.n_inputs is None:
            self.set_inputs(int(x.shape[0]))
        elif x.shape[0] != self.n_inputs:
            self.set_inputs(int(x.shape[0]))  # raises: a different field width
        k = self._kernel
        return x if k is None else k @ x

    def match(self, u: np.ndarray) -> np.ndarray:
        """Layer 1: matching degrees ``z`` (m,) of a prepared input ``u`` (n,), in [0, 1]."""
        m = self.size
        if m == 0:
            return np.zeros(0)
        r = self.prototypes[:m]
        sim = self.similarity
        if sim == "gaussian":
            d2 = self._sq[:m] - 2.0 * (r @ u) + float(u @ u)
            np.maximum(d2, 0.0, out=d2)
            return np.exp(d2 * (-self._inv_w2 / u.shape[0]))
        if sim in ("dice", "inclusion"):
            uu = float(u @ u)
            if uu <= 0.0:  # nothing in the field (no target, nothing in reach): matches nothing
                return np.zeros(m)
            z = r @ u
            if sim == "dice":
                z *= 2.0
                z /= self._sq[:m] + uu
            else:  # prototypes are never all-zero (reinforce skips empty fields)
                z /= self._sq[:m]
                np.minimum(z, 1.0, out=z)
        elif sim == "or_min":
            # z_m = max_k min(u_k, r_mk) >= 0: the sensors with u_k = 0 add min(0, .) = 0, so
            # when few are active only those rows are read (exact; an obstacle field is mostly
            # dark: nothing within reach in most directions)
            z = kernels.or_min(self._proto_t, u, m)
        else:
            rt, t, uc = self._proto_t[:, :m], self._scratch[:, :m], u[:, None]
            if sim == "or_product":
                np.multiply(rt, uc, out=t)
            else:  # l1
                np.subtract(rt, uc, out=t)
                np.abs(t, out=t)
                z = 1.0 - t.sum(axis=0) / (u.shape[0] * self.width)
                return np.maximum(z, 0.0, out=z)
            z = np.maximum.reduce(t, axis=0)
        if self.width != 1.0:
            np.power(z, 1.0 / self.width, out=z)
        return z

    def combine(self, z: np.ndarray) -> float:
        """Layer 2, the output neuron: ``S_m T(v_m, z_m)`` (or the centre of gravity); 0 empty.

        ``"cog"``: ``y = sum_m z_m v_m / (background + sum_m z_m)``, the membership-weighted mean
        of the neurons' values (a zero-order Takagi-Sugeno inference), with a silent background
        neuron of value 0 and membership ``background``: far from everything learned the output
        is 0, and a neuron of value 0 (a landscape learned to be safe) pulls the output *down*,
        which no max s-norm can do.
        """
        m = self.size
        if m == 0:
            return 0.0
        v = self.weights[:m]
        if self.snorm == "cog":
            return float(z @ v) / (self.background + float(z.sum()))
        if self.snorm == "max" and self.tnorm == "product":
            return float(kernels.max_product(v, z))
        t = v * z if self.tnorm == "product" else np.minimum(v, z)
        if self.snorm == "max":
            return float(np.maximum.reduce(t))
        return float(1.0 - np.prod(1.0 - t))

    def output(self, x: np.ndarray) -> float:
        """``y`` in [0, 1] for a raw field ``x`` (n,)."""
        return self.combine(self.match(self.prepare(x)))

    # ------------------------------------------------------------ learning

    def reinforce(
        self,
        xs: Sequence[np.ndarray],
        credits: Sequence[float],
        target: float = 1.0,
        strength: float = 1.0,
    ) -> int:
        """Learn that inputs ``xs`` (most recent first) have value ``target``; return neurons added.

        Step 3 of the module docstring, one input at a time (a few per event), with the step
        ``c = strength * credit``: the winner, if it matches at least ``vigilance``, moves its
        prototype by ``rate c`` toward the input and its weight by ``weight_rate c`` toward
        ``target``. Otherwise a new neuron ``r = x`` starts from what the network now says,
        ``v = y + v0 c (target - y)``; with a max or probabilistic-sum output a neuron of value
        below ``prune_below`` could never lower the output, so none is added then.
        """
        added = 0
        for x, credit in zip(xs, credits, strict=True):
            c = strength * credit
            if c <= 0.0:
                continue
            u = self.prepare(np.asarray(x, dtype=np.float64))
            if not u.any():
                continue  # an empty field (no target, nothing in reach) carries no pattern
            z = self.match(u)
            best = int(np.argmax(z)) if z.size else -1
            if best >= 0 and z[best] >= self.vigilance:
                r = self.prototypes[best]
                if self.update == "art" and target >= 1.0:
                    r += (self.rate * c) * (np.minimum(u, r) - r)
                else:
                    r += (self.rate * c) * (u - r)
                self._sq[best] = _norm2(r)
                self._proto_t[:, best] = r
                v = self.weights[best]
                self.weights[best] = min(1.0, max(0.0, v + self.weight_rate * c * (target - v)))
                self.wins[best] += 1
                continue
            y = self.combine(z)
            v_new = y + self.v0 * c * (target - y)
            if self.snorm != "cog" and v_new < self.prune_below:
                continue
            self._add(u, v_new)
            added += 1
        if target < 1.0:
            self.prune()
        return added

    def extinguish(self, x: np.ndarray, step: float) -> bool:
        """Weaken the neuron that sets the output for ``x``: ``m* = argmax_m T(v_m, z_m)``,
        ``v_m* += weight_rate * step * z_m* * (0 - v_m*)``; prune. False if nothing fired.

        :meth:`reinforce` toward 0 adapts only a neuron matching ``x`` at least ``vigilance``;
        with a max output no new neuron can lower ``y``. So a landscape that matches a danger
        neuron only partly (an OR neuron's match is the current proximity: a wall 0.5 m away
        matches a wall met at contact to 0.67) could never be learned harmless, however often
        nothing happens there. This acts on the neuron responsible, in proportion to how much
        it fired.
        """
        if self.size == 0:
            return False
        u = self.prepare(np.asarray(x, dtype=np.float64))
        if not u.any():
            return False
        z = self.match(u)
        v = self.weights[: self.size]
        fired = v * z if self.tnorm == "product" else np.minimum(v, z)
        best = int(np.argmax(fired))
        c = step * z[best]
        w = self.weights[best]
        self.weights[best] = min(1.0, max(0.0, w + self.weight_rate * c * (0.0 - w)))
        self.prune()
        return True

    def decay(self, factor: float) -> None:
        """Multiply every weight by ``factor`` in [0, 1] (slow forgetting); prune."""
        if self.size and factor < 1.0:
            self.weights[: self.size] *= factor
            self.prune()

    def prune(self) -> int:
        """Remove neurons of value under ``prune_below`` (max/probsum outputs only: there they
        can never raise the output; a centre-of-gravity neuron of value 0 is knowledge)."""
        m = self.size
        if m == 0 or self.snorm == "cog":
            return 0
        keep = np.flatnonzero(self.weights[:m] >= self.prune_below)
        removed = m - keep.size
        if removed:
            k = keep.size
            self.prototypes[:k] = self.prototypes[keep]
            self._proto_t[:, :k] = self.prototypes[:k].T
            self.weights[:k] = self.weights[keep]
            self.wins[:k] = self.wins[keep]
            self._sq[:k] = self._sq[keep]
            self.size = k
        return removed

    def _add(self, u: np.ndarray, v: float) -> None:
        """A new neuron ``r = u`` with weight ``v``; when full it replaces the least useful one:
        the weakest (max/probsum) or the one that won fewest events (cog), the oldest on ties."""
        if self.size < self.capacity:
            i = self.size
            self.size += 1
        elif self.snorm == "cog":
            i = int(np.argmin(self.wins[: self.size]))
        else:
            i = int(np.argmin(self.weights[: self.size]))
        self.prototypes[i] = u
        self._proto_t[:, i] = u
        self._sq[i] = _norm2(self.prototypes[i])
        self.weights[i] = min(1.0, max(0.0, v))
        self.wins[i] = 1
