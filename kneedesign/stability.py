"""Tumble-stability margins of a contact set: GIIM, GIAM and the eq. 4 reward (pure numpy).

Valsecchi et al., "steep planetary terrain", section II.A, after Ribeiro et al. (CLAWAR 2020).
All inputs are in one world frame (metres, m/s^2); angles come back in radians.

.. math::

    \\mathbf a_{gi} = \\mathbf g - \\mathbf a_{com}                                   \\quad (1)

    \\theta_{margin} = \\min_{faces} \\arccos(\\hat n_{ab}\\cdot\\hat a_{gi}) - \\pi/2      \\quad (2)

    a_{margin} = \\min_{faces} -\\hat n_{ab}\\cdot \\mathbf a_{gi}                        \\quad (3)

    \\theta_{reward} = \\sum_{faces} [\\arccos(\\hat n_{ab}\\cdot\\hat a_{gi}) - \\pi/2]   \\quad (4)

Geometry (shared by :func:`margins` and :func:`margins_batch`):

1. Contacts are projected on the plane perpendicular to a_gi, with 2-D axes (u, v) chosen so that
   u x v = -a_gi/|a_gi| ("up"): counter-clockwise in (u, v) is counter-clockwise seen from the CoG.
2. Merging: sort contacts by depth along a_gi (deepest first, ties by input index); a contact is
   dropped when its projection lies within ``MERGE_TOL_M`` (1 mm) of the projection of any contact
   earlier in that order. So 3-D duplicates closer than 1 mm are one contact, and of contacts
   stacked along a_gi the deepest stands for them (a shallower one would give a spurious face whose
   normal is perpendicular to a_gi).
3. The tumbling axes are the edges of the 2-D convex hull of the projections, counter-clockwise.
   Interior points and points on a hull edge are dropped (collinear within sin(angle) <= 1e-9).
   Two contacts, or collinear ones, give the two faces (a, b) and (b, a) of the extreme points.
4. The face normal of edge (a, b) is n = (p_a - c) x (p_b - c), which points out of the stability
   pyramid. Per face the angle term is arccos(n.a_gi / |n||a_gi|) - pi/2 = -asin(n^.a^): positive when
   a_gi points inside. A face whose |n| vanishes (CoG on the tumbling axis) counts as 0 rad, 0 m/s^2.
5. Fewer than two contacts after merging, or |a_gi| < ``GIA_MIN_M_S2``, give
   giim = reward = -pi/2 and giam = -|a_gi|.

Batched padding convention: ``contacts`` is (T, N, 3); a row containing any NaN is padding (no
contact). :func:`pad_contacts` builds such an array from a list of (n_t, 3) arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from kneedesign.errors import ParameterError
from kneedesign.tolerances import COLLINEAR_SIN, DIVIDE_GUARD, NORMAL_MIN_M2

MERGE_TOL_M = 1e-3
"""Contacts whose projections are closer than this are one contact [m]."""
GIA_MIN_M_S2 = 1e-6
"""Below this |a_gi| the margins are undefined and the degenerate values are returned [m/s^2]."""
BATCH_CHUNK = 1024
"""Contact sets per vectorised chunk in margins_batch (keeps the (chunk, N, N) temporaries in cache)."""

G_WORLD_M_S2 = np.array([0.0, 0.0, -9.81])
"""Gravity in the world frame [m/s^2] (the issue's g; the simulator may rotate it for slopes)."""


@dataclass(frozen=True)
class Margins:
    """Stability margins of one contact set (floats) or of a batch (arrays of shape (T,)).

    Attributes:
        giim: gravito-inertial inclination margin, eq. 2 [rad]; negative = tumbling.
        giam: gravito-inertial acceleration margin, eq. 3 [m/s^2].
        reward: eq. 4, sum over faces of (angle - pi/2) [rad].
    """

    giim: float | np.ndarray
    giam: float | np.ndarray
    reward: float | np.ndarray


# ----------------------------------------------------------------------------------------- helpers
def _check(name: str, arr: np.ndarray, shape_tail: tuple[int, ...], ndim: int) -> np.ndarray:
    arr = np.asarray(arr, dtype=float)
    if arr.ndim != ndim or arr.shape[arr.ndim - len(shape_tail):] != shape_tail:
        want = "(" + ", ".join(["T", "N"][: ndim - len(shape_tail)] + [str(s) for s in shape_tail]) + ")"
        raise ParameterError(f"{name}: shape {arr.shape}, expected {want}")
    return arr


def _plane_basis(a_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors u, v (..., 3) perpendicular to a_hat with u x v = -a_hat."""
    up = -a_hat
    # Helper axis: the world axis least aligned with `up`, so the cross product is well conditioned.
    helper = np.zeros_like(up)
    idx = np.argmin(np.abs(up), axis=-1)
    np.put_along_axis(helper, idx[..., None], 1.0, axis=-1)
    u = np.cross(helper, up)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    v = np.cross(up, u)
    return u, v


def _project(contacts: np.ndarray, com: np.ndarray, gia: np.ndarray):
    """Project (T, N, 3) contacts: returns xy (T, N, 2), depth along a_hat (T, N), |a_gi| (T,)."""
    gia_norm = np.linalg.norm(gia, axis=-1)
    a_hat = gia / np.where(gia_norm > 0.0, gia_norm, 1.0)[:, None]
    u, v = _plane_basis(np.where(gia_norm[:, None] > 0.0, a_hat, [0.0, 0.0, -1.0]))
    rel = contacts - com[:, None, :]
    xy = np.stack([np.einsum("tnk,tk->tn", rel, u), np.einsum("tnk,tk->tn", rel, v)], axis=-1)
    depth = np.einsum("tnk,tk->tn", rel, a_hat)
    return xy, depth, gia_norm


def _merge(xy: np.ndarray, depth: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Keep-mask (T, N) after merging projections closer than MERGE_TOL_M (deepest first)."""
    n = xy.shape[1]
    dx = xy[:, :, None, 0] - xy[:, None, :, 0]
    dy = xy[:, :, None, 1] - xy[:, None, :, 1]
    close = dx * dx + dy * dy < MERGE_TOL_M**2  # [t, i, j]
    # j precedes i in the order (depth descending, index ascending).
    di, dj = depth[:, :, None], depth[:, None, :]
    lower_index = np.arange(n)[None, :] < np.arange(n)[:, None]  # [i, j]: j < i
    precedes = (dj > di) | ((dj == di) & lower_index[None])
    close &= precedes & valid[:, None, :]
    return valid & ~close.any(axis=2)


def _pseudo_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A value in (-2, 2] that increases with atan2(b, a) (cheaper than arctan2)."""
    s = b / np.maximum(np.abs(a) + np.abs(b), DIVIDE_GUARD)
    return np.where(a >= 0.0, s, np.where(b >= 0.0, 2.0, -2.0) - s)


def _face_terms(pa: np.ndarray, pb: np.ndarray, com: np.ndarray, gia: np.ndarray):
    """Per-face angle term (rad) and acceleration term (m/s^2) for edges a->b; shapes (..., 3) -> (...)."""
    n = np.cross(pa - com, pb - com)
    n_norm = np.linalg.norm(n, axis=-1)
    ok = n_norm > NORMAL_MIN_M2
    n_hat = n / np.where(ok, n_norm, 1.0)[..., None]
    accel = -np.einsum("...k,...k->...", n_hat, gia)
    gia_norm = np.linalg.norm(gia, axis=-1)
    cos = np.clip(-accel / np.where(gia_norm > 0.0, gia_norm, 1.0), -1.0, 1.0)
    angle = np.arccos(cos) - np.pi / 2.0
    return np.where(ok, angle, 0.0), np.where(ok, accel, 0.0)


# ------------------------------------------------------------------------------------- single set
def margins(contacts, com, gia) -> Margins:
    """Margins of one contact set.

    Args:
        contacts: (N, 3) world contact points [m]; N may be 0.
        com: (3,) centre of gravity [m].
        gia: (3,) gravito-inertial acceleration a_gi = g - a_com [m/s^2].

    Returns:
        Margins with float fields (see module docstring for the geometry).

    This is the reference implementation: it finds hull edges by their definition (every other point
    lies strictly left of the directed edge, or on the segment), while :func:`margins_batch` gift-wraps
    (vectorised over sets, walking the hull from its leftmost point), so the two cross-check each other.
    """
    contacts = np.asarray(contacts, dtype=float).reshape(-1, 3)
    com = _check("com", com, (3,), 1)
    gia = _check("gia", gia, (3,), 1)
    if not np.all(np.isfinite(contacts)) or not np.all(np.isfinite(com)) or not np.all(np.isfinite(gia)):
        raise ParameterError("margins: contacts, com and gia must be finite (use margins_batch for NaN padding)")
    xy, depth, gia_norm = _project(contacts[None], com[None], gia[None])
    keep = _merge(xy, depth, np.ones(xy.shape[:2], bool))[0]
    pts, xy = contacts[keep], xy[0, keep]
    a_norm = float(gia_norm[0])
    if len(pts) < 2 or a_norm < GIA_MIN_M_S2:
        return Margins(giim=-np.pi / 2, giam=-a_norm, reward=-np.pi / 2)

    # Directed pair (i, j) is a CCW hull edge iff every other point k lies strictly left of i -> j
    # or on the open segment (i, j). Evaluated for all (i, j, k) at once.
    d = xy[None, :, :] - xy[:, None, :]  # [i, j] = p_j - p_i
    cross = d[:, :, None, 0] * d[:, None, :, 1] - d[:, :, None, 1] * d[:, None, :, 0]  # [i, j, k]
    length = np.linalg.norm(d, axis=-1)
    scale = length[:, :, None] * length[:, None, :]
    along = np.einsum("ijc,ikc->ijk", d, d) / np.where(length > 0, length**2, 1.0)[:, :, None]
    left = cross > COLLINEAR_SIN * scale
    on_segment = (np.abs(cross) <= COLLINEAR_SIN * scale) & (along > 0.0) & (along < 1.0)
    m = len(pts)
    others = ~np.eye(m, dtype=bool)[:, None, :] & ~np.eye(m, dtype=bool)[None, :, :]  # k != j, k != i
    is_edge = np.all(left | on_segment | ~others, axis=2) & ~np.eye(m, dtype=bool)
    edges = np.argwhere(is_edge)
    ia, ib = edges.T
    angle, accel = _face_terms(pts[ia], pts[ib], com, gia)
    return Margins(giim=float(angle.min()), giam=float(accel.min()), reward=float(angle.sum()))


# ------------------------------------------------------------------------------------------ batch
def pad_contacts(contact_sets: Sequence[np.ndarray], n_max: int | None = None) -> np.ndarray:
    """Stack variable-size (n_t, 3) contact arrays into (T, N, 3), padding with NaN rows."""
    sizes = [len(np.asarray(c).reshape(-1, 3)) for c in contact_sets]
    n = max(sizes, default=0) if n_max is None else n_max
    if sizes and max(sizes) > n:
        raise ParameterError(f"pad_contacts: n_max={n} but a set has {max(sizes)} contacts")
    out = np.full((len(contact_sets), max(n, 1), 3), np.nan)
    for t, c in enumerate(contact_sets):
        c = np.asarray(c, dtype=float).reshape(-1, 3)
        out[t, : len(c)] = c
    return out


def margins_batch(contacts, com, gia) -> Margins:
    """Margins of T contact sets at once (vectorised over T).

    Args:
        contacts: (T, N, 3) world contact points [m]; rows with any NaN are padding.
        com: (T, 3) centres of gravity [m].
        gia: (T, 3) gravito-inertial accelerations [m/s^2].

    Returns:
        Margins whose fields are float arrays of shape (T,).
    """
    contacts = _check("contacts", contacts, (3,), 3)
    t_count, n, _ = contacts.shape
    com = _check("com", com, (3,), 2)
    gia = _check("gia", gia, (3,), 2)
    if com.shape[0] != t_count or gia.shape[0] != t_count:
        raise ParameterError(f"margins_batch: T mismatch contacts {t_count}, com {com.shape[0]}, gia {gia.shape[0]}")
    valid = ~np.isnan(contacts).any(axis=2)
    giim, giam, reward = (np.empty(t_count) for _ in range(3))
    # Sets sorted by size and cut into cache-sized chunks, each trimmed to its largest set: the
    # hull work is O(N^2) per set, so padding costs time.
    by_size = np.argsort(valid.sum(axis=1), kind="stable")
    for start in range(0, t_count, BATCH_CHUNK):
        idx = by_size[start:start + BATCH_CHUNK]
        pts, ok = _compact(contacts[idx], valid[idx])
        giim[idx], giam[idx], reward[idx] = _margins_chunk(pts, ok, com[idx], gia[idx])
    return Margins(giim=giim, giam=giam, reward=reward)


def _compact(pts: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Move the masked-in rows of each set first and trim to the largest count (at least 1)."""
    width = max(int(mask.sum(axis=1).max(initial=0)), 1)
    if not (mask[:, 1:] & ~mask[:, :-1]).any():  # every set's rows already first (the contact sensors sort
        return pts[:, :width], mask[:, :width]  # theirs; no merge): the stable order is the identity
    order = np.argsort(~mask, axis=1, kind="stable")
    order = order[:, :width]
    return np.take_along_axis(pts, order[..., None], axis=1), np.take_along_axis(mask, order, axis=1)


def _margins_chunk(contacts: np.ndarray, valid: np.ndarray, com: np.ndarray, gia: np.ndarray):
    """margins_batch on one chunk: (T, N, 3) contacts with validity mask -> giim, giam, reward (T,)."""
    pts = np.where(valid[..., None], contacts, 0.0)
    xy, depth, gia_norm = _project(pts, com, gia)
    keep = _merge(xy, depth, valid)
    both, keep = _compact(np.concatenate([pts, xy], axis=2), keep)
    pts, xy = both[..., :3], both[..., 3:]
    n = pts.shape[1]

    # Gift wrapping, vectorised. For every point i the candidate CCW successor is the most clockwise
    # other point, ordered by a pseudo-angle measured from the direction p_i -> centroid (inside the
    # cone of a hull vertex); ties within COLLINEAR_SIN go to the farthest point, so points on an
    # edge are skipped. The hull is then walked from its leftmost point along the successors.
    x, y = xy[..., 0], xy[..., 1]
    n_keep = keep.sum(axis=1)
    cx = np.where(keep, x, 0.0).sum(axis=1) / np.maximum(n_keep, 1)
    cy = np.where(keep, y, 0.0).sum(axis=1) / np.maximum(n_keep, 1)
    rx, ry = (cx[:, None] - x)[..., None], (cy[:, None] - y)[..., None]  # (T, N, 1)
    dx = x[:, None, :] - x[:, :, None]  # [t, i, j] = x_j - x_i
    dy = y[:, None, :] - y[:, :, None]
    other = keep[:, None, :] & ~np.eye(n, dtype=bool)[None]
    pseudo = np.where(other, _pseudo_angle(rx * dx + ry * dy, rx * dy - ry * dx), np.inf)
    lo = pseudo.min(axis=2, keepdims=True)
    tied = pseudo <= lo + COLLINEAR_SIN
    succ = np.argmax(np.where(tied, dx * dx + dy * dy, -1.0), axis=2)  # (T, N)

    rows = np.arange(len(pts))
    start = np.lexsort((np.where(keep, y, np.inf), np.where(keep, x, np.inf)), axis=1)[:, 0]
    vertex = np.zeros(keep.shape, dtype=bool)
    cur = start.copy()
    walking = n_keep >= 2
    for _ in range(n):
        vertex[rows[walking], cur[walking]] = True
        cur = succ[rows, cur]
        walking &= cur != start
        if not walking.any():
            break

    pb = np.take_along_axis(pts, succ[..., None], axis=1)
    angle, accel = _face_terms(pts, pb, com[:, None, :], gia[:, None, :])
    m = vertex.sum(axis=1)
    giim = np.where(vertex, angle, np.inf).min(axis=1)
    giam = np.where(vertex, accel, np.inf).min(axis=1)
    reward = np.where(vertex, angle, 0.0).sum(axis=1)
    degenerate = (m < 2) | (gia_norm < GIA_MIN_M_S2)
    giim = np.where(degenerate, -np.pi / 2, giim)
    reward = np.where(degenerate, -np.pi / 2, reward)
    giam = np.where(degenerate, -gia_norm, giam)
    return giim, giam, reward
