"""Range-of-motion search for one revolute joint: moving bodies rotate about a fixed axis past static ones.

Method (no dense collision sampling):

1. **Bounding-volume culling.** For every (moving, static) pair the bounding spheres give, in closed
   form, the angle windows in which the pair can touch at all (the moving sphere centre runs on a
   circle about the axis); pairs whose extents along the axis do not overlap never touch (rotation
   keeps axial coordinates). Outside its windows a pair is never queried. A static solid of
   revolution about the axis (a coaxial drive housing) is at a constant distance: queried once.
2. **Conservative advancement.** While a pair is closer than ``d``, its closest points lie within
   ``rho_static + d`` of the axis, so the distance falls by at most ``min(L_i, rho_static + d)`` per
   radian (``L_i`` = largest distance of the moving body from the axis): the pair cannot touch
   within ``d`` divided by that rate. ``d`` comes from the convex pieces (a lower bound on the exact
   distance, fast GJK). Steps never shrink below ``angle_tol_rad / 2``; each sample is checked with an
   exact collision query (mesh BVH), and the first colliding sample is bisected to
   ``angle_tol_rad / 10``.
3. **Minimum clearance** over an angle range is a per-pair Lipschitz branch-and-bound (Piyavskii
   bound with the same slope bound, tightened by the sphere and axial bounds) on the piece distance,
   then the exact distance at the minimising angle.

Angles are joint angles [rad]. Poses are 4x4 homogeneous transforms in one common (static) frame.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import fcl
import numpy as np

from kneedesign.clearance.bodies import Body
from kneedesign.errors import GeometryError
from kneedesign.tolerances import CENTRE_SWING_M2, ZERO_NORM

Pair = tuple[str, str]
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Tolerances:
    """Numerical tolerances of the search.

    Attributes:
        angle_tol_rad: resolution of the free-range ends (default 0.01 rad); ends are bisected to a tenth.
        contact_tol_m: a pair closer than this at the nominal angle is "in contact" (default 0.1 mm).
        mount_depth_tol_m: a pair in contact at nominal whose exact shapes interpenetrate deeper than
            this is a collision, not a mounting interface (default 1 mm).
        distance_tol_m: absolute accuracy of the minimum clearance (default 0.2 mm).
        distance_rtol: relative accuracy of the minimum clearance (default 2 %).
    """

    angle_tol_rad: float = 0.01
    contact_tol_m: float = 1e-4
    mount_depth_tol_m: float = 1e-3
    distance_tol_m: float = 2e-4
    distance_rtol: float = 0.02


@dataclass(frozen=True)
class FreeRange:
    """Largest collision-free joint interval containing the nominal angle.

    Attributes:
        lo_rad, hi_rad: last verified collision-free angles [rad] (or the sweep limits).
        lo_pair, hi_pair: the pair that collides just beyond each end; None when the sweep limit ends it.
        lo_hit_rad, hi_hit_rad: first colliding angle found beyond each end (None at a sweep limit).
    """

    lo_rad: float
    hi_rad: float
    lo_pair: Pair | None
    hi_pair: Pair | None
    lo_hit_rad: float | None
    hi_hit_rad: float | None

    def contains(self, lo_rad: float, hi_rad: float) -> bool:
        """True when [lo_rad, hi_rad] lies inside the free range."""
        return self.lo_rad <= lo_rad and hi_rad <= self.hi_rad


@dataclass(frozen=True)
class Clearance:
    """Smallest distance found: ``distance_m`` [m] (0 when colliding) between ``pair`` at ``angle_rad``."""

    distance_m: float
    pair: Pair | None
    angle_rad: float | None


@dataclass
class _Obj:
    body: Body
    exact: fcl.CollisionObject
    pieces: list[fcl.CollisionObject]
    pose_ref: np.ndarray  # 4x4 pose at q_ref (moving) or fixed pose (static)
    q_set: float | None = None
    # cylindrical summary about the sweep axis (set by RevoluteSweep._summarise)
    rho_max_m: float = 0.0  # largest distance of the body from the axis
    axial_m: tuple[float, float] = (0.0, 0.0)  # extent along the axis
    centre_axial_m: float = 0.0  # bounding-sphere centre: coordinate along the axis
    centre_perp_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # and its part normal to the axis
    coaxial: bool = False  # a solid of revolution about the axis


@dataclass
class _PairData:
    i: int  # moving index
    j: int  # static index
    lipschitz_m: float  # max speed of any point of the moving body [m/rad]
    rho_static_m: float  # largest distance of the static body from the axis [m]
    invariant: bool  # static body is a solid of revolution about the axis: distance is constant
    axial_gap_m: float  # gap between the bodies' extents along the axis (rotation-invariant bound) [m]
    a_m2: float  # squared centre distance = a - b cos(delta - beta)
    b_m2: float
    beta_rad: float
    r_sum_m: float
    exact_m: float | None = None  # cached exact distance of an invariant pair [m]


_DIST_REQ = fcl.DistanceRequest()
_COLL_REQ = fcl.CollisionRequest()
_CONTACT_REQ = fcl.CollisionRequest(num_max_contacts=100_000, enable_contact=True)


def _tf(pose: np.ndarray) -> fcl.Transform:
    return fcl.Transform(np.ascontiguousarray(pose[:3, :3]), np.ascontiguousarray(pose[:3, 3]))


def _dist(a: fcl.CollisionObject, b: fcl.CollisionObject) -> float:
    return float(fcl.distance(a, b, _DIST_REQ, fcl.DistanceResult()))


def _collide(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    return fcl.collide(a, b, _COLL_REQ, fcl.CollisionResult()) > 0


class RevoluteSweep:
    """Moving bodies rotating about one joint axis against static bodies.

    Args:
        moving: (body, pose) pairs; pose = 4x4 body pose at joint angle ``q_ref_rad``.
        static: (body, pose) pairs; fixed poses.
        axis_point_m: (3,) a point on the joint axis [m].
        axis_dir: (3,) joint axis direction (positive rotation by the right-hand rule).
        q_ref_rad: joint angle at which the moving poses are given [rad].
        tolerances: search tolerances.
        skip: name pairs (moving, static) that are never tested (e.g. bodies of one rigid link).
    """

    def __init__(
        self,
        moving: Sequence[tuple[Body, np.ndarray]],
        static: Sequence[tuple[Body, np.ndarray]],
        axis_point_m: Sequence[float],
        axis_dir: Sequence[float],
        q_ref_rad: float = 0.0,
        tolerances: Tolerances = Tolerances(),
        skip: Iterable[Pair] = (),
    ) -> None:
        axis = np.asarray(axis_dir, float)
        if axis.shape != (3,) or np.linalg.norm(axis) < ZERO_NORM:
            raise GeometryError(f"axis_dir={np.asarray(axis_dir).tolist()} must be a nonzero 3-vector")
        self.axis = axis / np.linalg.norm(axis)
        self.point = np.asarray(axis_point_m, float).reshape(3)
        self.q_ref = float(q_ref_rad)
        ax, ay, az = self.axis
        self._k = np.array([[0.0, -az, ay], [az, 0.0, -ax], [-ay, ax, 0.0]])
        self._k2 = self._k @ self._k
        self.tol = tolerances
        self.stats = {"collide": 0, "piece_distance": 0, "exact_distance": 0}  # query counters
        self.moving = [self._obj(b, p) for b, p in moving]
        self.static = [self._obj(b, p) for b, p in static]
        names = [o.body.name for o in self.moving + self.static]
        if len(set(names)) != len(names):
            raise GeometryError(f"body names must be unique, got duplicates in {sorted(names)}")
        for o in self.static:
            self._place(o, o.pose_ref)
        for o in self.moving + self.static:
            self._summarise(o)
        skip_set = {frozenset(p) for p in skip}
        self.pairs = [
            self._pair(i, j)
            for i in range(len(self.moving))
            for j in range(len(self.static))
            if frozenset((self.moving[i].body.name, self.static[j].body.name)) not in skip_set
        ]

    # ----------------------------------------------------------------- setup
    @staticmethod
    def _obj(body: Body, pose: np.ndarray) -> _Obj:
        pose = np.asarray(pose, float)
        if pose.shape != (4, 4):
            raise GeometryError(f"pose of {body.name!r} must be 4x4, got {pose.shape}")
        return _Obj(body, fcl.CollisionObject(body.exact), [fcl.CollisionObject(g) for g in body.pieces], pose)

    @staticmethod
    def _place(o: _Obj, pose: np.ndarray) -> None:
        tf = _tf(pose)
        o.exact.setTransform(tf)
        for p in o.pieces:
            p.setTransform(tf)

    def _summarise(self, o: _Obj) -> None:
        """Radial reach, axial extent and bounding-sphere centre of a body about the axis."""
        a, p = self.axis, self.point
        rel = o.body.support_m @ o.pose_ref[:3, :3].T + o.pose_ref[:3, 3] - p
        ax = rel @ a
        o.rho_max_m = float(np.sqrt(np.maximum(np.einsum("ij,ij->i", rel, rel) - ax**2, 0.0)).max())
        o.axial_m = (float(ax.min()), float(ax.max()))
        u = o.pose_ref[:3, :3] @ o.body.center_m + o.pose_ref[:3, 3] - p
        o.centre_axial_m = float(u @ a)
        o.centre_perp_m = tuple(float(x) for x in u - o.centre_axial_m * a)
        o.coaxial = self._coaxial(o)

    def _pair(self, i: int, j: int) -> _PairData:
        mo, so = self.moving[i], self.static[j]
        (ux, uy, uz), (wx, wy, wz), (ax, ay, az) = mo.centre_perp_m, so.centre_perp_m, self.axis
        triple = ax * (uy * wz - uz * wy) + ay * (uz * wx - ux * wz) + az * (ux * wy - uy * wx)
        uu, ww = ux * ux + uy * uy + uz * uz, wx * wx + wy * wy + wz * wz
        beta = math.atan2(triple, ux * wx + uy * wy + uz * wz)  # angle turning u onto w about the axis
        axial_gap = max(0.0, so.axial_m[0] - mo.axial_m[1], mo.axial_m[0] - so.axial_m[1])
        return _PairData(
            i, j, max(mo.rho_max_m, 1e-9), so.rho_max_m, so.coaxial, axial_gap,
            (mo.centre_axial_m - so.centre_axial_m) ** 2 + uu + ww, 2.0 * math.sqrt(uu * ww),
            beta, mo.body.radius_m + so.body.radius_m,
        )

    def _coaxial(self, o: _Obj, tol: float = 1e-9) -> bool:
        """True for a sphere centred on the axis or a cylinder about the axis (rotation-invariant)."""
        c = o.pose_ref[:3, 3] - self.point
        on_axis = np.linalg.norm(c - (c @ self.axis) * self.axis) < tol
        if o.body.kind == "sphere":
            return bool(on_axis)
        if o.body.kind == "cylinder":
            return bool(on_axis and abs(abs(o.pose_ref[:3, 2] @ self.axis) - 1.0) < tol)
        return False

    def _rate(self, pr: _PairData, d_m: float) -> float:
        """Bound on how fast the pair distance can fall while it is below d_m [m/rad].

        Closest points of the moving body lie within d_m of the static body, hence at most
        rho_static + d_m from the axis, and move no faster than that per radian.
        """
        return min(pr.lipschitz_m, pr.rho_static_m + d_m)

    def names(self, pair: _PairData) -> Pair:
        return (self.moving[pair.i].body.name, self.static[pair.j].body.name)

    def pose(self, i: int, q_rad: float) -> np.ndarray:
        """4x4 pose of moving body ``i`` at joint angle ``q_rad``."""
        dq = q_rad - self.q_ref
        rot = np.eye(4)
        rot[:3, :3] += math.sin(dq) * self._k + (1.0 - math.cos(dq)) * self._k2  # Rodrigues
        rot[:3, 3] = self.point - rot[:3, :3] @ self.point
        return rot @ self.moving[i].pose_ref

    def _set(self, i: int, q: float) -> _Obj:
        o = self.moving[i]
        if o.q_set != q:
            self._place(o, self.pose(i, q))
            o.q_set = q
        return o

    # -------------------------------------------------------- sphere bounds
    def _sphere_windows(self, pr: _PairData, q_lo: float, q_hi: float) -> list[tuple[float, float]]:
        """Sub-intervals of [q_lo, q_hi] in which the bounding spheres of the pair overlap."""
        r2 = pr.r_sum_m**2
        if pr.axial_gap_m > 0.0:
            return []
        if pr.b_m2 < CENTRE_SWING_M2:
            return [(q_lo, q_hi)] if pr.a_m2 <= r2 else []
        k = (pr.a_m2 - r2) / pr.b_m2
        if k > 1.0:
            return []
        if k <= -1.0:
            return [(q_lo, q_hi)]
        half = math.acos(k)
        centre = self.q_ref + pr.beta_rad
        out = []
        n0 = math.floor((q_lo - centre - half) / _TWO_PI)
        n1 = math.ceil((q_hi - centre + half) / _TWO_PI)
        for n in range(n0, n1 + 1):
            a, b = centre + n * _TWO_PI - half, centre + n * _TWO_PI + half
            a, b = max(a, q_lo), min(b, q_hi)
            if a <= b:
                if out and a <= out[-1][1]:
                    out[-1] = (out[-1][0], b)
                else:
                    out.append((a, b))
        return out

    def _sphere_lb(self, pr: _PairData, q_lo: float, q_hi: float) -> float:
        """Lower bound on the pair distance over [q_lo, q_hi] [m]: bounding spheres and axial gap."""
        centre = self.q_ref + pr.beta_rad
        n = math.ceil((q_lo - centre) / _TWO_PI)
        if centre + n * _TWO_PI <= q_hi:
            cos_max = 1.0
        else:
            cos_max = max(math.cos(q_lo - centre), math.cos(q_hi - centre))
        return max(math.sqrt(max(pr.a_m2 - pr.b_m2 * cos_max, 0.0)) - pr.r_sum_m, pr.axial_gap_m)

    # ------------------------------------------------------- pair queries
    def _lb(self, pr: _PairData, q: float) -> float:
        """Distance of the convex pieces at q (<= exact distance) [m]; 0 when they overlap."""
        mo, so = self._set(pr.i, q), self.static[pr.j]
        self.stats["piece_distance"] += 1
        d = min(_dist(a, b) for a in mo.pieces for b in so.pieces)
        return max(d, 0.0)

    def _collides(self, pr: _PairData, q: float) -> bool:
        self.stats["collide"] += 1
        return _collide(self._set(pr.i, q).exact, self.static[pr.j].exact)

    def _exact(self, pr: _PairData, q: float) -> float:
        """Exact distance at q [m]; 0 when colliding (cached for rotation-invariant pairs)."""
        if pr.invariant and pr.exact_m is not None:
            return pr.exact_m
        d = self._exact_uncached(pr, q)
        if pr.invariant:
            pr.exact_m = d
        return d

    def _exact_uncached(self, pr: _PairData, q: float) -> float:
        mo, so = self._set(pr.i, q), self.static[pr.j]
        self.stats["collide"] += 1
        if _collide(mo.exact, so.exact):
            return 0.0
        self.stats["exact_distance"] += 1
        return max(_dist(mo.exact, so.exact), 0.0)

    def _depth(self, pr: _PairData, q: float) -> float:
        """Largest penetration depth of the exact geometries' contacts at q [m] (0 when apart).

        For meshes FCL reports one contact per intersecting triangle; the deepest one is taken.
        """
        mo, so = self._set(pr.i, q), self.static[pr.j]
        res = fcl.CollisionResult()
        if fcl.collide(mo.exact, so.exact, _CONTACT_REQ, res) == 0:
            return 0.0
        return max((float(c.penetration_depth) for c in res.contacts), default=0.0)

    def _by_names(self, pairs: Iterable[Pair]) -> set[frozenset]:
        return {frozenset(p) for p in pairs}

    def _active(self, exclude: Iterable[Pair]) -> list[_PairData]:
        ex = self._by_names(exclude)
        return [pr for pr in self.pairs if frozenset(self.names(pr)) not in ex]

    # ------------------------------------------------------------- public
    def contacts_at(self, q_rad: float, exclude: Iterable[Pair] = ()) -> list[tuple[Pair, float, float]]:
        """Pairs within ``contact_tol_m`` at q: list of (pair, exact distance [m], penetration depth [m])."""
        out = []
        for pr in self._active(exclude):
            if self._sphere_lb(pr, q_rad, q_rad) > self.tol.contact_tol_m:
                continue
            if self._lb(pr, q_rad) > self.tol.contact_tol_m:
                continue
            d = self._exact(pr, q_rad)
            if d <= self.tol.contact_tol_m:
                out.append((self.names(pr), d, self._depth(pr, q_rad) if d == 0.0 else 0.0))
        return out

    def split_contacts(self, q_nominal_rad: float) -> tuple[list[Pair], list[Pair]]:
        """Pairs in contact at the nominal angle, split into (mounting interfaces, collisions).

        A pair touching at nominal (distance <= contact_tol_m) is a mounting interface when the
        exact geometries interpenetrate by no more than ``mount_depth_tol_m``; deeper overlap is a
        collision already present at the nominal pose.
        """
        mounting, colliding = [], []
        for pair, _, depth in self.contacts_at(q_nominal_rad):
            (colliding if depth > self.tol.mount_depth_tol_m else mounting).append(pair)
        return mounting, colliding

    def colliding_at(self, q_rad: float, exclude: Iterable[Pair] = ()) -> list[Pair]:
        """Pairs whose exact geometries collide at q."""
        return [
            self.names(pr)
            for pr in self._active(exclude)
            if self._sphere_lb(pr, q_rad, q_rad) <= 0.0 and self._collides(pr, q_rad)
        ]

    def clearance_at(self, q_rad: float, exclude: Iterable[Pair] = ()) -> Clearance:
        """Exact smallest distance over all non-excluded pairs at q (0 when colliding)."""
        best = Clearance(math.inf, None, q_rad)
        for pr in sorted(self._active(exclude), key=lambda pr: self._sphere_lb(pr, q_rad, q_rad)):
            if self._sphere_lb(pr, q_rad, q_rad) >= best.distance_m:
                break
            if self._lb(pr, q_rad) >= best.distance_m:
                continue
            d = self._exact(pr, q_rad)
            if d < best.distance_m:
                best = Clearance(d, self.names(pr), q_rad)
        return best

    def free_range(
        self, q_nominal_rad: float, q_min_rad: float, q_max_rad: float, exclude: Iterable[Pair] = ()
    ) -> FreeRange:
        """Largest collision-free interval in [q_min, q_max] containing the nominal angle.

        Pairs listed in ``exclude`` (mounting interfaces) are not tested.
        """
        if not q_min_rad <= q_nominal_rad <= q_max_rad:
            raise GeometryError(
                f"q_nominal_rad={q_nominal_rad:.4f} must lie in [q_min_rad, q_max_rad]=[{q_min_rad:.4f}, {q_max_rad:.4f}]"
            )
        active = self._active(exclude)
        lo = self._first_contact(active, q_nominal_rad, q_min_rad, -1)
        hi = self._first_contact(active, q_nominal_rad, q_max_rad, +1)
        return FreeRange(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])

    def _first_contact(
        self, active: list[_PairData], q0: float, q_end: float, s: int
    ) -> tuple[float, Pair | None, float | None]:
        """Walk from q0 towards q_end (direction s); return (last free angle, pair, hit angle)."""
        best_free, best_hit, best_pair = q_end, None, None
        lo, hi = (q_end, q0) if s < 0 else (q0, q_end)
        tasks = []
        for pr in active:
            for a, b in self._sphere_windows(pr, lo, hi):
                start, stop = (b, a) if s < 0 else (a, b)
                tasks.append((s * start, start, stop, pr))
        tasks.sort(key=lambda t: t[0])
        for _, start, stop, pr in tasks:
            limit = best_hit if best_hit is not None else q_end
            if s * (start - limit) >= 0:
                break
            if s * (stop - limit) > 0:
                stop = limit
            found = self._advance(pr, start, stop, s)
            if found is not None and (best_hit is None or s * (found[1] - best_hit) < 0):
                best_free, best_hit, best_pair = found[0], found[1], self.names(pr)
        return best_free, best_pair, best_hit

    def _advance(self, pr: _PairData, start: float, stop: float, s: int) -> tuple[float, float] | None:
        """Conservative advancement of one pair from a free angle ``start`` to ``stop``.

        Returns (last free, first colliding) angles after bisection, or None if free up to stop.
        """
        h_min = 0.5 * self.tol.angle_tol_rad
        q = start
        if self._collides(pr, q):
            return (q, q)
        if pr.invariant:
            return None
        while s * (stop - q) > 0:
            d = self._lb(pr, q)
            step = max(d / self._rate(pr, d), h_min)
            q_next = q + s * step
            if s * (q_next - stop) > 0:
                q_next = stop
            if self._collides(pr, q_next):
                return self._bisect(pr, q, q_next)
            q = q_next
        return None

    def _bisect(self, pr: _PairData, q_free: float, q_hit: float) -> tuple[float, float]:
        while abs(q_hit - q_free) > 0.1 * self.tol.angle_tol_rad:
            mid = 0.5 * (q_free + q_hit)
            if self._collides(pr, mid):
                q_hit = mid
            else:
                q_free = mid
        return q_free, q_hit

    def min_clearance(self, q_lo_rad: float, q_hi_rad: float, exclude: Iterable[Pair] = ()) -> Clearance:
        """Smallest distance over [q_lo, q_hi] and all non-excluded pairs.

        Per pair, a branch-and-bound on the convex-piece distance (a lower bound of the exact one)
        finds its minimising angle, where the exact distance is taken; pairs whose bound cannot beat
        the best exact distance so far (less max(distance_tol_m, distance_rtol * value)) are skipped.
        0 means a collision inside the range.
        """
        if q_hi_rad < q_lo_rad:
            raise GeometryError(f"q_hi_rad={q_hi_rad:.4f} must be >= q_lo_rad={q_lo_rad:.4f}")
        # constant-distance pairs first: one query each gives an early incumbent
        active = sorted(self._active(exclude),
                        key=lambda pr: (not pr.invariant, self._sphere_lb(pr, q_lo_rad, q_hi_rad)))
        best = Clearance(math.inf, None, None)
        for pr in active:
            if self._sphere_lb(pr, q_lo_rad, q_hi_rad) >= best.distance_m - self._eps(best.distance_m):
                if pr.invariant:
                    continue
                break
            val, q = self._pair_min(pr, q_lo_rad, q_hi_rad, best.distance_m)
            if val is None:
                continue
            d = self._exact(pr, q)
            if d < best.distance_m:
                best = Clearance(d, self.names(pr), q)
            if best.distance_m <= 0.0:
                break
        return best

    def _eps(self, value: float) -> float:
        return max(self.tol.distance_tol_m, self.tol.distance_rtol * value) if math.isfinite(value) else 0.0

    def _pair_min(self, pr: _PairData, a: float, b: float, incumbent: float) -> tuple[float | None, float]:
        """Piyavskii branch-and-bound of the piece distance of one pair on [a, b].

        Returns (minimum found, angle) or (None, nan) when the pair cannot beat ``incumbent``.
        """
        if pr.invariant:
            val = self._lb(pr, a)
            return (val, a) if val < incumbent else (None, math.nan)
        n0 = max(1, math.ceil((b - a) / 0.25))
        grid = np.linspace(a, b, n0 + 1)
        vals = [self._lb(pr, float(q)) for q in grid]
        k = int(np.argmin(vals))
        best, best_q = vals[k], float(grid[k])
        # bound g = min(f, cap) instead of f: its slope is limited by closest points within cap
        cap = min(best, incumbent)
        lip = self._rate(pr, cap)
        heap = []

        def push(q1: float, f1: float, q2: float, f2: float) -> None:
            g1, g2 = min(f1, cap), min(f2, cap)
            bound = max(0.5 * (g1 + g2 - lip * (q2 - q1)), self._sphere_lb(pr, q1, q2))
            heapq.heappush(heap, (bound, q1, f1, q2, f2))

        for q1, f1, q2, f2 in zip(grid[:-1], vals[:-1], grid[1:], vals[1:]):
            push(float(q1), f1, float(q2), f2)
        while heap:
            bound, q1, f1, q2, f2 = heapq.heappop(heap)
            target = min(best, incumbent)
            if bound >= target - self._eps(target) or q2 - q1 < 1e-4 or best <= 0.0:
                if bound >= target - self._eps(target) or best <= 0.0:
                    break
                continue
            qm = 0.5 * (q1 + q2)
            fm = self._lb(pr, qm)
            if fm < best:
                best, best_q = fm, qm
            push(q1, f1, qm, fm)
            push(qm, fm, q2, f2)
        if best >= incumbent:
            return None, math.nan
        return best, best_q
