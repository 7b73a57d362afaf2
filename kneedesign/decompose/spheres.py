"""Fit a set of spheres to a target solid, for a sphere budget, a protrusion allowance or an error.

Every sphere is centred inside the target at a point ``c`` whose distance to the target's boundary is
``d(c)``; its radius is ``d(c) + P`` with one protrusion allowance ``P`` for the set, so no point of the
union lies farther than ``P`` outside the target. With the centres fixed, the surface-to-union gap of a
target sample drops by exactly ``P``: the gap ``g0`` at ``P = 0`` decides every objective in closed form.

Two layouts, chosen by measurement (``studies/sphere_count``):

- ``rings`` (wheels, needs the tread band): one to three rings of spheres about the wheel axis, each ring
  on the tyre's medial surface, with its own count and phase. The gap of a sample to a ring depends only
  on the nearest sphere in angle, so the whole configuration space is searched exactly in milliseconds.
- ``greedy`` (any watertight part): candidate centres on inward normals of surface samples, each with
  its inscribed radius, then a greedy set cover of the surface samples.

Modes (one of them):
- ``protrusion_m`` given: the set of at most ``max_count`` spheres that covers most of the focus surface;
- default: the smallest allowance ``P <= max_protrusion_m`` reaching ``coverage_target`` within
  ``max_count`` spheres (the cap and the best coverage when even the cap is not enough);
- ``max_error_m`` given: the fewest spheres whose gap (99th percentile) and protrusion both stay below it.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from kneedesign.decompose.meshutil import SurfaceDistance
from kneedesign.decompose.sphere_metrics import COVERAGE_EPS_M, Tread
from kneedesign.errors import ParameterError

_RING_SEARCH_SAMPLES = 2500
_GREEDY_COVER_SAMPLES = 5000
_FIT_MARGIN = 0.003  # fit a little above the coverage target: the fit samples are not the metric samples


@dataclass(frozen=True)
class SphereFitOptions:
    """Options of :func:`fit_spheres`.

    Attributes:
        max_count: sphere budget, 1..512.
        protrusion_m: fixed protrusion allowance [m] (maximise coverage), or None.
        max_error_m: error target [m] (fewest spheres), or None. Exclusive with ``protrusion_m``.
        max_protrusion_m: cap on the allowance [m] when it is chosen by the fitter (default mode), or
            None for 2 % of the part's size (the wheel diameter, else the largest bounding-box side).
        coverage_target: share of focus samples to bring within 1 mm, 0.5..1 (default 0.99).
        method: "auto" (rings when a tread is given, else greedy), "rings" or "greedy".
        n_fit_samples: target-surface samples used by the fit, 500..200000.
        seed: seed of the fit's sampling.
    """

    max_count: int = 64
    protrusion_m: float | None = None
    max_error_m: float | None = None
    max_protrusion_m: float | None = None
    coverage_target: float = 0.99
    method: str = "auto"
    n_fit_samples: int = 12000
    seed: int = 0

    def __post_init__(self) -> None:
        if not 1 <= int(self.max_count) <= 512:
            raise ParameterError(f"spheres max_count={self.max_count}: valid range 1..512")
        for name in ("protrusion_m", "max_error_m", "max_protrusion_m"):
            value = getattr(self, name)
            if value is not None and not 0.0 <= float(value) <= 0.1:
                raise ParameterError(f"spheres {name}={value}: valid range 0..0.1 m")
        if self.protrusion_m is not None and self.max_error_m is not None:
            raise ParameterError("spheres: give protrusion_m or max_error_m, not both")
        if self.max_error_m is not None and self.max_error_m <= 0.0:
            raise ParameterError(f"spheres max_error_m={self.max_error_m}: must be > 0 m")
        if not 0.5 <= self.coverage_target <= 1.0:
            raise ParameterError(f"spheres coverage_target={self.coverage_target}: valid range 0.5..1")
        if self.method not in ("auto", "rings", "greedy"):
            raise ParameterError(f"spheres method={self.method!r}: valid options auto, rings, greedy")
        if not 500 <= self.n_fit_samples <= 200000:
            raise ParameterError(f"spheres n_fit_samples={self.n_fit_samples}: valid range 500..200000")


@dataclass(frozen=True)
class SphereSet:
    """A fitted sphere set, in the target's frame.

    Attributes:
        centers_m: (n, 3) sphere centres [m].
        radii_m: (n,) radii [m].
        protrusion_allowance_m: the allowance P [m]: no point of the union is farther outside.
        method: "rings" or "greedy".
        layout: description of the layout (ring radii, heights, counts) for reports.
    """

    centers_m: np.ndarray
    radii_m: np.ndarray
    protrusion_allowance_m: float
    method: str
    layout: dict = field(default_factory=dict)

    @property
    def count(self) -> int:
        """Number of spheres."""
        return int(len(self.radii_m))


# --- distances ---------------------------------------------------------------------------------------


def _planes(convex: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """Unique face planes (normals (k, 3), offsets (k,)) of a convex mesh."""
    normals = np.asarray(convex.face_normals)
    offsets = np.einsum("ij,ij->i", normals, convex.triangles[:, 0])
    planes = np.unique(np.round(np.c_[normals, offsets], 10), axis=0)
    return planes[:, :3], planes[:, 3]


class InsideDistance:
    """Distance [m] from points to a target's boundary, positive inside and negative outside.

    For convex targets the smallest distance to a face plane (exact inside, a lower bound of the
    magnitude outside); otherwise an FCL distance query (never above the exact distance, at most
    ``SurfaceDistance.TOLERANCE_M`` below it). Built once per target; the target is not modified.
    """

    def __init__(self, target: trimesh.Trimesh, convex: bool | None = None):
        self.target = target
        self.convex = bool(target.is_convex) if convex is None else bool(convex)
        if self.convex:
            self._normals, self._offsets = _planes(target)
        else:
            self._surface = SurfaceDistance(target)

    def __call__(self, points_m: np.ndarray) -> np.ndarray:
        points_m = np.asarray(points_m, float).reshape(-1, 3)
        if not self.convex:
            inside = self.target.contains(points_m)
            dist = self._surface(points_m)
            return np.where(inside, dist, -dist)
        out = np.empty(len(points_m))
        for start in range(0, len(points_m), 2048):
            chunk = points_m[start : start + 2048]
            out[start : start + 2048] = (self._offsets[None, :] - chunk @ self._normals.T).min(axis=1)
        return out


def inside_distance(target: trimesh.Trimesh, points_m: np.ndarray, convex: bool | None = None) -> np.ndarray:
    """Signed distance [m] to the target's boundary, positive inside (see :class:`InsideDistance`)."""
    return InsideDistance(target, convex)(points_m)


def _gap0(samples_m: np.ndarray, centers_m: np.ndarray, inscribed_m: np.ndarray) -> np.ndarray:
    """Surface-to-union gap [m] of each sample with zero allowance (may be negative inside spheres)."""
    out = np.empty(len(samples_m))
    for start in range(0, len(samples_m), 4096):
        chunk = samples_m[start : start + 4096]
        gaps = np.linalg.norm(chunk[:, None, :] - centers_m[None, :, :], axis=2) - inscribed_m[None, :]
        out[start : start + 4096] = gaps.min(axis=1)
    return out


# --- objectives --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Goal:
    """The fit objective resolved for one part: eps, the fixed allowance or its cap, the target share."""

    mode: str  # "fixed", "min_protrusion", "max_error"
    allowance_m: float  # fixed allowance (fixed, max_error) or its cap (min_protrusion)
    eps_m: float
    share: float  # share of focus samples to cover (with the fit margin)


def _resolve_goal(options: SphereFitOptions, size_m: float) -> _Goal:
    share = min(1.0, options.coverage_target + _FIT_MARGIN)
    if options.protrusion_m is not None:
        return _Goal("fixed", float(options.protrusion_m), COVERAGE_EPS_M, share)
    if options.max_error_m is not None:
        return _Goal("max_error", float(options.max_error_m), float(options.max_error_m), 0.99 + _FIT_MARGIN)
    cap = options.max_protrusion_m if options.max_protrusion_m is not None else 0.02 * size_m
    return _Goal("min_protrusion", float(cap), COVERAGE_EPS_M, share)


def _score(g0: np.ndarray, count: np.ndarray, goal: _Goal) -> tuple[np.ndarray, np.ndarray]:
    """Score candidate layouts: returns (key, allowance) with the lowest key best.

    Args:
        g0: (k, n) zero-allowance gaps of k layouts over n focus samples [m].
        count: (k,) sphere counts.
    """
    count = np.asarray(count, float)
    if goal.mode == "fixed":
        coverage = (g0 <= goal.eps_m + goal.allowance_m).mean(axis=1)
        # more coverage first (exactly: a larger budget only adds layouts, so coverage never drops),
        # then fewer spheres
        hits = np.round(coverage * g0.shape[1])
        return -hits * 1e4 + count, np.full(len(count), goal.allowance_m)
    needed = np.maximum(np.quantile(g0, goal.share, axis=1) - goal.eps_m, 0.0)
    if goal.mode == "max_error":
        ok = needed <= goal.allowance_m
        return np.where(ok, count, 1e9 + needed), np.full(len(count), goal.allowance_m)
    ok = needed <= goal.allowance_m
    coverage_at_cap = (g0 <= goal.eps_m + goal.allowance_m).mean(axis=1)
    # feasible layouts: least allowance (0.05 mm bins), then fewer spheres; else most coverage at the cap
    key = np.where(ok, np.floor(needed / 5e-5) * 1e4 + count, 1e9 - coverage_at_cap * 1e6 + count * 1e-3)
    return key, np.minimum(needed, goal.allowance_m)


# --- rings ---------------------------------------------------------------------------------------------


def _axis_frame(tread: Tread) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    axis = np.asarray(tread.axis, float)
    axis = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    return np.asarray(tread.center_m, float), axis, u, v


def _ring_centers(tread: Tread, radius_m: float, height_m: float, n: int, phase: float) -> np.ndarray:
    origin, axis, u, v = _axis_frame(tread)
    theta = (np.arange(n) + phase) * 2.0 * np.pi / n
    return origin + height_m * axis + radius_m * (np.outer(np.cos(theta), u) + np.outer(np.sin(theta), v))


def _medial_rings(dist: InsideDistance, tread: Tread, heights_m: np.ndarray) -> np.ndarray:
    """For each axial height, the ring radius of the largest inscribed sphere that touches the tread.

    Returns:
        (k, 3) rows of (ring radius [m], height [m], inscribed radius [m]); rows with no inside point dropped.
    """
    origin, axis, u, _ = _axis_frame(tread)
    radii = np.linspace(0.2 * tread.radius_m, tread.radius_m, 161)
    pts = origin + heights_m[:, None, None] * axis + radii[None, :, None] * u
    local = dist
    if dist.convex:
        # the probes lie in the half-plane of +u: only faces facing that way, or the flat sides, can be
        # nearest (the target is near-axisymmetric); the final radii use every face
        target = dist.target
        normals = np.asarray(target.face_normals)
        radial = normals - np.outer(normals @ axis, axis)
        near = (normals @ u >= 0.7 * np.linalg.norm(radial, axis=1)) | (np.linalg.norm(radial, axis=1) < 0.3)
        local = InsideDistance(trimesh.Trimesh(target.vertices, target.faces[near], process=False), convex=True)
    d = local(pts.reshape(-1, 3)).reshape(len(heights_m), len(radii))
    rows = []
    tol = 2e-3 * tread.radius_m
    for h, dh in zip(heights_m, d):
        inside = np.flatnonzero(dh > 0.0)
        if len(inside) == 0:
            continue
        edge = radii[inside[-1]] + dh[inside[-1]]  # where the target ends at this height (the tread)
        # walking in from the tread, the tread stays the nearest boundary until the sides take over:
        # the innermost such point carries the largest sphere that still touches the tread
        touching = dh >= (edge - radii) - tol
        k = inside[-1]
        while k > 0 and touching[k - 1] and dh[k - 1] > 0.0:
            k -= 1
        rows.append((radii[k], h, dh[k]))
    return np.array(rows).reshape(-1, 3)


def _ring_gap(cyl: tuple[np.ndarray, np.ndarray, np.ndarray], ring: np.ndarray, counts: np.ndarray, phase: float) -> np.ndarray:
    """Zero-allowance gaps (len(counts), n) of samples to one ring, via the nearest sphere in angle."""
    r, y, theta = cyl
    rc, yc, dc = ring
    step = 2.0 * np.pi / counts[:, None]
    delta = ((theta[None, :] / step - phase + 0.5) % 1.0 - 0.5) * step
    dist2 = r * r + rc * rc + (y - yc) ** 2 - 2.0 * r * rc * np.cos(delta)
    return np.sqrt(np.maximum(dist2, 0.0)) - dc


def _family_combos(kind: str, max_count: int, saturating: bool) -> np.ndarray:
    """Sphere counts per ring, (k, rings), within the budget; only budget-filling ones if ``saturating``."""
    if kind == "one":
        n = np.arange(3, max_count + 1)[:, None]
    elif kind == "two":
        n = np.repeat(np.arange(3, max_count // 2 + 1), 2)[:, None].reshape(-1, 2)
    else:
        side, centre = np.meshgrid(np.arange(3, max_count // 2 + 1), np.arange(3, max_count + 1), indexing="ij")
        n = np.c_[side.ravel(), side.ravel(), centre.ravel()]
    total = n.sum(axis=1)
    n = n[total <= max_count]
    if saturating and len(n):
        if kind == "three":
            n = n[n.sum(axis=1) > max_count - 2]
        else:
            n = n[-1:]
    return n


def _fit_rings(dist, tread, focus_m, goal, max_count) -> tuple[list, float]:
    """Search ring layouts; returns ([(ring row, count, phase), ...], allowance).

    Stage 1 scores every family (ring positions and phases) with budget-filling counts; stage 2 searches
    all counts of the three best families.
    """
    origin, axis, u, v = _axis_frame(tread)
    if len(focus_m) > _RING_SEARCH_SAMPLES:  # the search ranks layouts; the final allowance uses them all
        focus_m = focus_m[np.random.default_rng(0).choice(len(focus_m), _RING_SEARCH_SAMPLES, replace=False)]
    rel = focus_m - origin
    y = rel @ axis
    radial = rel - np.outer(y, axis)
    cyl = (np.linalg.norm(radial, axis=1), y, np.arctan2(radial @ v, radial @ u))
    y_mid = 0.5 * (y.min() + y.max())
    half = 0.5 * (y.max() - y.min())
    offsets = np.linspace(0.0, 0.9 * half, 10)
    heights = np.r_[y_mid + offsets, y_mid - offsets[1:]]
    rings = _medial_rings(dist, tread, heights)
    if len(rings) == 0:
        raise ParameterError("spheres method=rings: no point of the target lies on the tread rings")
    by_offset = {round(h - y_mid, 9): row for row, h in zip(rings, rings[:, 1])}
    centre = by_offset.get(0.0)
    families = []  # (kind, [(ring row, phase), ...])
    if centre is not None:
        families.append(("one", [(centre, 0.0)]))
    for off in offsets[1:]:
        up, down = by_offset.get(round(off, 9)), by_offset.get(round(-off, 9))
        if up is None or down is None:
            continue
        for phase in (0.0, 0.5):
            families.append(("two", [(up, 0.0), (down, phase)]))
            if centre is not None:
                families.append(("three", [(up, 0.0), (down, phase), (centre, 0.25)]))
    if max_count < 6:
        families = [f for f in families if f[0] == "one"]

    def evaluate(family, combos):
        _, members = family
        gaps = None
        for j, (ring, phase) in enumerate(members):
            counts, inverse = np.unique(combos[:, j], return_inverse=True)
            g = _ring_gap(cyl, ring, counts, phase)[inverse]
            gaps = g if gaps is None else np.minimum(gaps, g)
        key, allowance = _score(gaps, combos.sum(axis=1), goal)
        best = int(np.argmin(key))
        return key[best], allowance[best], combos[best]

    stage1 = []
    for family in families:
        combos = _family_combos(family[0], max_count, saturating=True)
        if len(combos):
            stage1.append((evaluate(family, combos)[0], len(stage1), family))
    if not stage1:
        raise ParameterError(f"spheres method=rings: max_count={max_count} is below 3 spheres")
    stage1.sort(key=lambda item: (item[0], item[1]))
    best = None
    # every family gets the full count search: a larger budget then only adds layouts, so the chosen
    # coverage never drops as the budget grows (pruning to the best few families broke that)
    for _, order, family in stage1:
        key, allowance, counts = evaluate(family, _family_combos(family[0], max_count, saturating=False))
        if best is None or (key, order) < (best[0], best[1]):
            best = (key, order, allowance, [(ring, int(n), phase) for (ring, phase), n in zip(family[1], counts)])
    return best[3], float(best[2])


def _ring_error_met(layout, focus_m, tread, dist, goal) -> bool:
    """Whether a ring layout meets the max-error goal (gap quantile within twice the error)."""
    centers = np.vstack([_ring_centers(tread, ring[0], ring[1], int(n), phase) for ring, n, phase in layout])
    g0 = _gap0(focus_m, centers, dist(centers))
    return bool(np.quantile(g0, goal.share) - goal.eps_m <= goal.allowance_m)


# --- greedy --------------------------------------------------------------------------------------------


def _cover_pairs(centers, inscribed, focus_m, max_reach_m):
    """(candidate, sample, gap) triples for every sample within ``inscribed + max_reach_m`` of a centre.

    Candidates come out in ascending order; gap = |sample - centre| - inscribed radius [m].
    """
    lists = cKDTree(focus_m).query_ball_point(centers, inscribed + max_reach_m)
    lengths = np.fromiter(map(len, lists), np.int64, len(lists))
    cols = np.fromiter(itertools.chain.from_iterable(lists), np.int64, int(lengths.sum()))
    rows = np.repeat(np.arange(len(centers)), lengths)
    gaps = np.linalg.norm(focus_m[cols] - centers[rows], axis=1) - inscribed[rows]
    return rows, cols, gaps


def _greedy_order(pairs, n_candidates, n_samples, reach_m, max_count, share) -> list[int]:
    """Greedy set cover: indices of candidates in pick order, stopping at ``share`` or ``max_count``.

    A candidate covers the samples whose gap is within ``reach_m``. Lazy evaluation: a candidate's gain
    only shrinks as samples get covered, so a stale gain on top of the heap is recomputed and pushed
    back until the top one is current. Ties go to the lower index.
    """
    rows, cols, gaps = pairs
    keep = gaps <= reach_m
    rows, cols = rows[keep], cols[keep]
    ptr = np.searchsorted(rows, np.arange(n_candidates + 1))
    sizes = np.diff(ptr)
    covered = np.zeros(n_samples, bool)
    heap = [(-int(n), int(i)) for i, n in enumerate(sizes) if n]
    heapq.heapify(heap)
    order: list[int] = []
    need = share * n_samples
    n_covered = 0
    while heap and len(order) < max_count and n_covered < need:
        neg, i = heapq.heappop(heap)
        members = cols[ptr[i] : ptr[i + 1]]
        gain = int(np.count_nonzero(~covered[members]))
        if gain == 0:
            continue
        if gain < -neg:  # stale: re-queue with its current gain
            heapq.heappush(heap, (-gain, i))
            continue
        order.append(i)
        covered[members] = True
        n_covered += gain
    return order


def _candidates(dist, focus_m, normals, rng, n_seeds=700) -> tuple[np.ndarray, np.ndarray]:
    """Candidate centres on inward normals at several depths, with their inscribed radii (> 0).

    Centres outside the target, and centres far past the medial axis (nearest surface sample much closer
    than the depth), are dropped before the exact distance query.
    """
    pick = rng.choice(len(focus_m), min(n_seeds, len(focus_m)), replace=False)
    half_extent = 0.5 * float(np.ptp(dist.target.bounds, axis=0).max())
    depths = half_extent * np.geomspace(0.6, 0.01, 10)
    centers = (focus_m[pick][None, :, :] - depths[:, None, None] * normals[pick][None, :, :]).reshape(-1, 3)
    depth = np.repeat(depths, len(pick))
    upper, _ = cKDTree(focus_m).query(centers)
    keep = upper >= 0.5 * depth
    if not dist.convex:
        keep &= dist.target.contains(centers)
    centers = centers[keep]
    inscribed = dist(centers)
    keep = inscribed > 1e-5
    return centers[keep], inscribed[keep]


def _fit_greedy(dist, focus_m, normals, goal, max_count, rng) -> tuple[np.ndarray, np.ndarray, float]:
    centers, inscribed = _candidates(dist, focus_m, normals, rng)
    if len(centers) == 0:
        raise ParameterError("spheres method=greedy: no candidate centre lies inside the target")
    if goal.mode == "min_protrusion":
        trials = goal.allowance_m * np.array([0.25, 0.5, 0.75, 1.0])
    else:
        trials = np.array([goal.allowance_m])
    best = None
    cover_m = focus_m  # the set cover runs on a subset; every candidate set is scored on all samples
    if len(cover_m) > _GREEDY_COVER_SAMPLES:
        cover_m = focus_m[np.random.default_rng(0).choice(len(focus_m), _GREEDY_COVER_SAMPLES, replace=False)]
    pairs = _cover_pairs(centers, inscribed, cover_m, goal.eps_m + float(trials.max()))
    for allowance in trials:
        order = _greedy_order(pairs, len(centers), len(cover_m), goal.eps_m + allowance, max_count, goal.share)
        g0 = _gap0(focus_m, centers[order], inscribed[order])[None, :]
        key, needed = _score(g0, np.array([len(order)]), goal)
        if best is None or key[0] < best[0]:
            best = (key[0], order, needed[0])
    _, order, allowance = best
    return centers[order], inscribed[order], float(allowance)


# --- entry point ---------------------------------------------------------------------------------------


def fit_spheres(target: trimesh.Trimesh, tread: Tread | None = None, options: SphereFitOptions | None = None) -> SphereSet:
    """Fit a sphere set to a watertight target solid.

    Args:
        target: the solid to approximate (a wheel's convex hull, a part's mesh) [m].
        tread: the wheel's tread band: the focus of the fit, and enables the ring layout. None: the whole
            surface is the focus.
        options: see :class:`SphereFitOptions`.

    Returns:
        The sphere set; every centre lies strictly inside the target.
    """
    options = options or SphereFitOptions()
    method = options.method
    if method == "auto":
        method = "rings" if tread is not None else "greedy"
    if method == "rings" and tread is None:
        raise ParameterError("spheres method=rings: needs the wheel's tread (axis, centre, radius)")
    dist = InsideDistance(target)
    rng = np.random.default_rng(options.seed)
    samples, face_index = trimesh.sample.sample_surface(target, options.n_fit_samples, seed=rng)
    focus = tread.mask(samples) if tread is not None else np.ones(len(samples), bool)
    focus_m = np.array(samples[focus], dtype=float)
    normals = np.array(target.face_normals[face_index[focus]], dtype=float)
    size_m = 2.0 * tread.radius_m if tread is not None else float(np.ptp(target.bounds, axis=0).max())
    goal = _resolve_goal(options, size_m)
    if method == "rings":
        budgets = [options.max_count]
        if goal.mode == "max_error":  # the fewest spheres: widen the budget only as far as needed
            budgets = [b for b in (16, 32, 64, 128, 256) if b < options.max_count] + [options.max_count]
        for budget in budgets:
            layout, allowance = _fit_rings(dist, tread, focus_m, goal, budget)
            if goal.mode != "max_error" or _ring_error_met(layout, focus_m, tread, dist, goal):
                break
        centers = np.vstack([_ring_centers(tread, ring[0], ring[1], int(n), phase) for ring, n, phase in layout])
        inscribed = dist(centers)
        # the search used each ring's inscribed radius at one angle; recompute the allowance exactly
        if goal.mode == "min_protrusion":
            key, needed = _score(_gap0(focus_m, centers, inscribed)[None, :], np.array([len(centers)]), goal)
            allowance = float(needed[0])
        info = {
            "rings": [
                {"radius_m": float(ring[0]), "height_m": float(ring[1]), "count": int(n), "phase": float(phase)}
                for ring, n, phase in layout
            ]
        }
    else:
        centers, inscribed, allowance = _fit_greedy(dist, focus_m, normals, goal, options.max_count, rng)
        info = {}
    keep = inscribed > 0.0  # a centre outside the target never appears
    return SphereSet(
        centers_m=centers[keep],
        radii_m=inscribed[keep] + allowance,
        protrusion_allowance_m=float(allowance),
        method=method,
        layout=info,
    )
