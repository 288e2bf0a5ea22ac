"""Compatibility distance between two genomes (docs/odneat_algorithm.md §6.1; Stanley & Miikkulainen
2002, eq. 1).

Only enabled links count. With ``N = max(|L1|, |L2|)``, ``r`` the smaller of the two genomes' largest
innovations, and every distinct innovation visited once::

    matching  (same innovation, source and target in both):  W += |w1 - w2|,  M += 1
    otherwise innovation <  r: disjoint (D += 1);  innovation >= r: excess (E += 1)
    delta = c_excess * E / N + c_disjoint * D / N + c_weight * W / M

An innovation present in both genomes with different end-points (a gene re-pointed by the reference's
add-node) counts once. Guards: ``N = 0`` gives no structural term; ``M = 0`` gives no weight term, or an
infinite distance (never compatible) under ``reference_nan_distance``, as Java's ``0/0 = NaN`` does.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from odneat.config import OdneatConfig
from odneat.genome import Genome
from odneat.numba_cache import compile_on_fresh_stack as _compile_on_fresh_stack

__all__ = ["DistanceTerms", "compatibility_distance", "compatibility_terms"]


class DistanceTerms(NamedTuple):
    """The parts of a compatibility distance: gene counts, normaliser and mean weight difference."""

    excess: int
    disjoint: int
    matching: int
    n: int
    mean_weight_diff: float


@numba.njit(cache=True)
def _terms(a: np.ndarray, b: np.ndarray) -> tuple[int, int, int, int, float]:  # pragma: no cover - compiled
    na = a.shape[0]
    nb = b.shape[0]
    n = max(na, nb)
    if na == 0 or nb == 0:
        r = -math.inf
    else:
        r = min(a[na - 1, 0], b[nb - 1, 0])
    i = 0
    j = 0
    excess = 0
    disjoint = 0
    matching = 0
    wsum = 0.0
    while i < na or j < nb:
        if j >= nb or (i < na and a[i, 0] < b[j, 0]):
            innov = a[i, 0]
            i += 1
        elif i >= na or b[j, 0] < a[i, 0]:
            innov = b[j, 0]
            j += 1
        else:
            innov = a[i, 0]
            same = a[i, 1] == b[j, 1] and a[i, 2] == b[j, 2]
            if same:
                wsum += abs(a[i, 3] - b[j, 3])
                matching += 1
            i += 1
            j += 1
            if same:
                continue
        if innov < r:
            disjoint += 1
        else:
            excess += 1
    mean_w = wsum / matching if matching > 0 else 0.0
    return excess, disjoint, matching, n, mean_w


@numba.njit(cache=True)
def _distance(
    a: np.ndarray, b: np.ndarray, c_excess: float, c_disjoint: float, c_weight: float, nan_mode: bool
) -> float:  # pragma: no cover - compiled
    excess, disjoint, matching, n, mean_w = _terms(a, b)
    if matching == 0 and nan_mode:
        return math.inf
    d = 0.0
    if n > 0:
        d = c_excess * excess / n + c_disjoint * disjoint / n
    return d + c_weight * mean_w


def compatibility_terms(g1: Genome, g2: Genome) -> DistanceTerms:
    """Excess, disjoint and matching counts, ``N`` and the mean weight difference of two genomes."""
    e, d, m, n, w = _terms(g1.link_matrix(), g2.link_matrix())
    return DistanceTerms(int(e), int(d), int(m), int(n), float(w))


def compatibility_distance(g1: Genome, g2: Genome, config: OdneatConfig) -> float:
    """The compatibility distance ``delta`` of two genomes under ``config``'s coefficients."""
    return float(
        _distance(
            g1.link_matrix(),
            g2.link_matrix(),
            config.c_excess,
            config.c_disjoint,
            config.c_weight,
            config.reference_nan_distance,
        )
    )


_compile_on_fresh_stack(globals())
