"""Statistics of sample histories accumulated one sample at a time, in float64, resumable.

A study at scale does not keep every history: it folds each sample into running statistics as
the sample arrives and stores only what it needs. Two accumulators, both with a ``state()`` that
can be written to a file and a ``from_state`` that continues exactly where it stopped:

* :class:`WeightedMoments` — the probability-weighted mean and standard deviation of histories
  ``(n_steps,)`` by West's weighted form of Welford's update (D. H. D. West, *Updating mean and
  variance estimates: an improved method*, Comm. ACM 22(9), 1979). Numerically stable (no
  ``Σ x² − (Σ x)²`` cancellation), so a drifting response whose mean is fifty times its spread
  keeps its standard deviation to float64 rounding.
* :class:`AlignedHistogram` — the histogram of histories at chosen instants on one value grid of
  ``n_bins`` bins of width ``2**k`` aligned at integer multiples of the width. The width is the
  smallest power of two for which every value seen fits in ``n_bins`` bins; when a new value
  does not fit, the width doubles (aligned bins nest, so merging pairs is exact). The counts are
  integers, so the final histogram depends on the set of samples only, never on the order in
  which they arrived (a pool or a cluster delivers them in completion order).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["WeightedMoments", "AlignedHistogram"]


class WeightedMoments:
    """Running probability-weighted mean and variance of histories.

    Parameters
    ----------
    n_steps : int
        Length of every history.

    Notes
    -----
    After samples ``x_q`` with weights ``p_q``: ``weight = Σ p_q``, ``mean = Σ p_q x_q / weight``
    and ``m2 = Σ p_q (x_q − mean)²``; :meth:`std` is ``sqrt(m2 / weight)``, the population
    (probability-weighted) standard deviation, which for weights summing to one is
    ``sqrt(Σ p_q (x_q − mean)²)``.
    """

    def __init__(self, n_steps: int):
        if int(n_steps) != n_steps or n_steps < 1:
            raise ValueError(f"n_steps must be a positive integer, got {n_steps!r}")
        self.weight = 0.0
        self.count = 0
        self.mean = np.zeros(int(n_steps))
        self.m2 = np.zeros(int(n_steps))

    def add(self, values: ArrayLike, probability: float) -> None:
        """Fold in one history.

        Parameters
        ----------
        values : array_like, shape (n_steps,)
        probability : float
            Its weight, ``> 0``.
        """
        x = np.asarray(values, dtype=float)
        if x.shape != self.mean.shape:
            raise ValueError(f"values must have shape {self.mean.shape}, got {x.shape}")
        p = float(probability)
        if not p > 0.0:
            raise ValueError(f"probability must be positive, got {probability!r}")
        self.weight += p
        self.count += 1
        delta = x - self.mean
        self.mean += (p / self.weight) * delta
        self.m2 += p * delta * (x - self.mean)

    def std(self) -> NDArray[np.float64]:
        """Weighted standard deviation, shape (n_steps,) (zeros before any sample)."""
        if self.weight == 0.0:
            return np.zeros_like(self.m2)
        return np.sqrt(np.maximum(self.m2 / self.weight, 0.0))

    def state(self) -> dict[str, object]:
        """Arrays and scalars that :meth:`from_state` restores exactly."""
        return {"mean": self.mean.copy(), "m2": self.m2.copy(), "weight": self.weight,
                "count": self.count}

    @classmethod
    def from_state(cls, state: Mapping[str, object]) -> "WeightedMoments":
        """Continue from a :meth:`state`."""
        mean = np.asarray(state["mean"], dtype=float)
        acc = cls(mean.size)
        acc.mean[...] = mean
        acc.m2[...] = np.asarray(state["m2"], dtype=float)
        acc.weight = float(state["weight"])
        acc.count = int(state["count"])
        return acc


#: Smallest exponent of the bin width relative to the largest magnitude seen: bins narrower than
#: ``2**-40`` of it are not useful and keep bin indices within int64.
_RELATIVE_FLOOR = 40


class AlignedHistogram:
    """Histogram of histories at fixed instants on an aligned power-of-two value grid.

    Parameters
    ----------
    n_times : int
        Instants at which every history is binned (one histogram per instant, one grid for all).
    n_bins : int
        Number of bins, ``>= 3``.

    Notes
    -----
    Bin ``j`` covers ``[j w, (j + 1) w)`` with ``w = 2**k``; the stored bins are
    ``j0 … j0 + n_bins − 1``. ``k`` is the smallest integer (but at least
    ``floor(log2 max|x|) − 40``) for which ``floor(max x / w) − floor(min x / w) < n_bins``
    over every value seen. If the values fit at ``w`` they fit at ``2w`` (the index span at
    most halves, plus one), so the smallest fitting ``k`` of a growing set only grows, and the
    incremental update reaches the same ``k`` and the same integer counts as a single pass over
    the whole set in any order.
    """

    def __init__(self, n_times: int, n_bins: int):
        if int(n_times) != n_times or n_times < 1:
            raise ValueError(f"n_times must be a positive integer, got {n_times!r}")
        if int(n_bins) != n_bins or n_bins < 3:
            raise ValueError(f"n_bins must be an integer >= 3, got {n_bins!r}")
        self.n_bins = int(n_bins)
        self.counts = np.zeros((int(n_times), self.n_bins), dtype=np.int64)
        self.count = 0
        self.k: int | None = None  # bin width 2**k
        self.j0 = 0                # index of the first stored bin
        self.lo = math.inf         # smallest and largest value seen
        self.hi = -math.inf

    # -- the grid ----------------------------------------------------------------------------

    @property
    def width(self) -> float:
        """Bin width [unit of the values] (nan before any sample)."""
        return math.nan if self.k is None else math.ldexp(1.0, self.k)

    def edges(self) -> NDArray[np.float64]:
        """Bin edges, shape (n_bins + 1,)."""
        return (self.j0 + np.arange(self.n_bins + 1)) * self.width

    def density(self, total_weight: float | None = None) -> NDArray[np.float64]:
        """Counts as a density, shape (n_times, n_bins) [1/unit]: ``counts / (count · w)``."""
        n = self.count if total_weight is None else total_weight
        if self.k is None or n == 0:
            return np.zeros(self.counts.shape)
        return self.counts / (float(n) * self.width)

    @staticmethod
    def _span(lo: float, hi: float, k: int) -> tuple[int, int]:
        return math.floor(math.ldexp(lo, -k)), math.floor(math.ldexp(hi, -k))

    def _k_for(self, lo: float, hi: float) -> int:
        """Smallest admissible k at least the current one for which [lo, hi] fits."""
        amax = max(abs(lo), abs(hi))
        floor_k = (math.frexp(amax)[1] - 1 - _RELATIVE_FLOOR) if amax > 0 else -1000
        k = floor_k if self.k is None else max(self.k, floor_k)
        if hi > lo:  # jump close to the answer, then walk to the smallest fitting k
            k = max(k, math.ceil(math.log2((hi - lo) / (self.n_bins - 1))) - 2)
        while True:
            a, b = self._span(lo, hi, k)
            if b - a < self.n_bins:
                return k
            k += 1

    def _regrid(self, lo: float, hi: float) -> None:
        k = self._k_for(lo, hi)
        a, _ = self._span(lo, hi, k)
        if self.k is None:
            self.k, self.j0 = k, a
            return
        shift = k - self.k
        if shift == 0 and a == self.j0:
            return
        old = self.j0 + np.arange(self.n_bins)
        new_index = np.array([(int(j) >> shift) - a for j in old])
        merged = np.zeros_like(self.counts)
        for src, dst in enumerate(new_index):
            if self.counts[:, src].any():
                merged[:, dst] += self.counts[:, src]
        self.counts = merged
        self.k, self.j0 = k, a

    # -- samples -----------------------------------------------------------------------------

    def add(self, values: ArrayLike) -> None:
        """Bin one history's values at the instants.

        Parameters
        ----------
        values : array_like, shape (n_times,)
            Finite values.
        """
        x = np.asarray(values, dtype=float)
        if x.shape != (self.counts.shape[0],):
            raise ValueError(f"values must have shape ({self.counts.shape[0]},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("values must be finite")
        lo, hi = min(self.lo, float(x.min())), max(self.hi, float(x.max()))
        self._regrid(lo, hi)
        self.lo, self.hi = lo, hi
        j = np.floor(np.ldexp(x, -self.k)).astype(np.int64) - self.j0
        self.counts[np.arange(x.size), j] += 1
        self.count += 1

    def state(self) -> dict[str, object]:
        """Arrays and scalars that :meth:`from_state` restores exactly."""
        return {"counts": self.counts.copy(), "count": self.count,
                "k": -100000 if self.k is None else self.k, "j0": self.j0,
                "lo": self.lo, "hi": self.hi}

    @classmethod
    def from_state(cls, state: Mapping[str, object]) -> "AlignedHistogram":
        """Continue from a :meth:`state`."""
        counts = np.asarray(state["counts"], dtype=np.int64)
        acc = cls(counts.shape[0], counts.shape[1])
        acc.counts[...] = counts
        acc.count = int(state["count"])
        k = int(state["k"])
        acc.k = None if k == -100000 else k
        acc.j0 = int(state["j0"])
        acc.lo, acc.hi = float(state["lo"]), float(state["hi"])
        return acc
