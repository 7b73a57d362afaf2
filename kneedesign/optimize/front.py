"""Pareto fronts and hypervolume of objective vectors (pure functions over arrays).

Every function takes *losses*: objective values turned into minimisation (a maximised objective is
negated, see :func:`losses`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def losses(values: np.ndarray, directions: Sequence[str]) -> np.ndarray:
    """(n, d) objective values -> (n, d) losses: "max" columns negated."""
    v = np.asarray(values, float).reshape(len(values), len(directions))
    sign = np.array([-1.0 if d == "max" else 1.0 for d in directions])
    return v * sign


def dominates(a: np.ndarray, b: np.ndarray) -> bool:
    """`a` Pareto-dominates `b` (minimisation)."""
    return bool(np.all(a <= b) and np.any(a < b))


def nondominated_ranks(F: np.ndarray) -> np.ndarray:
    """Rank of every row of (n, d) losses: 0 = the Pareto front, 1 = the front once it is removed, ...
    Rows with a non-finite loss get the rank after the last finite front."""
    F = np.asarray(F, float)
    n = len(F)
    ranks = np.full(n, -1, int)
    finite = np.all(np.isfinite(F), axis=1) if n else np.zeros(0, bool)
    left = np.flatnonzero(finite)
    rank = 0
    while left.size:
        P = F[left]
        le = np.all(P[:, None, :] <= P[None, :, :], axis=2)   # le[i, j]: i <= j everywhere
        lt = np.any(P[:, None, :] < P[None, :, :], axis=2)
        dominated = np.any(le & lt, axis=0)                  # some i dominates j
        ranks[left[~dominated]] = rank
        left = left[dominated]
        rank += 1
    ranks[~finite] = rank
    return ranks


def hypervolume(F: np.ndarray, reference: np.ndarray) -> float:
    """Volume dominated by the rows of (n, d) losses and bounded by `reference` (exact, by slicing along
    the last axis; fine for the few hundred points of a study)."""
    F = np.asarray(F, float)
    ref = np.asarray(reference, float)
    if F.size == 0:
        return 0.0
    F = F[np.all(F < ref, axis=1)]
    if not len(F):
        return 0.0
    F = F[nondominated_ranks(F) == 0]
    d = F.shape[1]
    if d == 1:
        return float(ref[0] - F[:, 0].min())
    if d == 2:
        P = F[np.argsort(F[:, 0])]  # on a 2-D front y falls as x rises
        widths = np.diff(np.append(P[:, 0], ref[0]))
        return float(np.sum(widths * (ref[1] - P[:, 1])))
    P = F[np.argsort(F[:, -1])]
    vol = 0.0
    for i in range(len(P)):
        top = P[i + 1, -1] if i + 1 < len(P) else ref[-1]
        if top > P[i, -1]:
            vol += (top - P[i, -1]) * hypervolume(P[: i + 1, :-1], ref[:-1])
    return float(vol)


def reference_point(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ideal, reference) of (n, d) finite losses: the reference lies 10 % of the range beyond the nadir
    (10 % of |nadir|, or 1, on a flat axis), so the extreme front points still count."""
    F = np.asarray(F, float)
    ideal, nadir = F.min(axis=0), F.max(axis=0)
    span = nadir - ideal
    span = np.where(span > 0, span, np.where(np.abs(nadir) > 0, np.abs(nadir), 1.0))
    return ideal, nadir + 0.1 * span


def hypervolume_history(F: np.ndarray, feasible: np.ndarray) -> np.ndarray:
    """Normalised hypervolume of the feasible points among the first k rows, for every k (rows in trial order).

    Losses are scaled to [0, 1] between the ideal and the nadir of all feasible rows, with the reference
    point of :func:`reference_point`; 0 until the first feasible row."""
    F = np.asarray(F, float)
    ok = np.asarray(feasible, bool) & np.all(np.isfinite(F), axis=1)
    out = np.zeros(len(F))
    if not ok.any():
        return out
    ideal, ref = reference_point(F[ok])
    scale = ref - ideal
    G = (F - ideal) / scale
    r = np.ones(F.shape[1])
    front = np.zeros((0, F.shape[1]))
    hv = 0.0
    for k in range(len(F)):
        if ok[k] and not any(np.all(p <= G[k]) for p in front):
            front = np.vstack([front[~np.all(G[k] <= front, axis=1)], G[k]])
            hv = hypervolume(front, r)
        out[k] = hv
    return out
