"""Linear-elastic finite elements of one part: tetgen mesh, scikit-fem P2 tetrahedra, unit-load superposition.

Why P2 (10-node) tetrahedra: linear (P1) tetrahedra lock in bending. On a 100 x 10 x 10 mm cantilever P1 is
still 5 % stiff at 34 k elements (21 k DOF) and its element-constant stress is 2 % off, while P2 is within
1 % in deflection and 0.1 % in bending stress at 1.9 k elements (10 k DOF), solved in a fraction of the
time. Thin printed walls bend, so P2 is the better buy per degree of freedom.

How loads enter: a load acts on a *region* of the boundary (a set of surface triangles) as a traction
distributed like a rigid bolted/pinned joint would spread it,

.. math:: t(x) = F / A + \\omega \\times (x - c), \\qquad J \\omega = M_c,

with A, c, J the area, centroid and polar area-inertia tensor of the region and M_c the moment about c.
Its resultant is exactly F and its moment exactly M. Fixed regions clamp every displacement component.
The stiffness is factorised once (MKL PARDISO through `pypardiso` when it is installed, in single precision,
else SuperLU with a minimum-degree ordering in symmetric mode, in double) and solved once per unit load component
(3 forces + 3 moments per region); any load case is then a superposition `sigma = sum_k c_k sigma_k`, so
new load cases cost microseconds per element.

Accuracy contract of the solve (`ElasticModel.solve_rhs`): every solved column u of a load f has a relative
residual ||f - K u||_2 <= RESIDUAL_RTOL ||f||_2, checked after each solve. On a single-precision factor the
solve is conjugate gradients in double precision with that factor as the preconditioner (at most
MAX_PCG_STEPS steps; 3 on the bracket: 8e-3, 7e-6, 5e-10); a column that does not get there has the stiffness
factorised again in double precision. On a double factor the solve refines in double precision (at most
MAX_REFINEMENT_STEPS steps) and raises if it cannot get there. (1e-8 is what double
precision can promise: computing r = f - K u alone leaves about eps ||K|| ||u||, 3e-9 of ||f|| on a
200 x 50 x 10 mm plate, 5e-11 on the bracket.) What that implies for
the stress: u is the exact solution of the load f - r, so (linearity) the stress error is the stress of the
residual load r. A load of 1e-8 of the norm of f, even concentrated on one node, stresses the part by less
than 1e-5 of the peak stress of f (a node load's peak stress exceeds a distributed load's of the same norm by
about the ratio of the loaded area to an element's face, 1e2-1e3 here). So each solved stress field is
within STRESS_RTOL of its own peak von Mises stress, at every vertex; a superposition of unit solutions
sum c_k sigma_k is within STRESS_RTOL sum |c_k| peak_k. Before factorising, the fixed regions are checked to
hold every connected piece of the mesh (three non-collinear clamped nodes each): the stiffness is singular
exactly when they do not, and only then is that said.

Stresses: P2 stress is linear inside a tetrahedron and von Mises is a convex function of the stress, so
the element maximum is at one of its four vertices; stresses are sampled there.

Peak "away from singular points": a linear-elastic stress at a clamped edge, at the rim of a traction
patch or at a sharp re-entrant edge grows without bound under refinement, so the peak used for the
safety factor leaves out every element with a vertex within `singular_radius_m` of such an edge
(rims of loaded regions, and free concave surface edges sharper than `SHARP_EDGE_DEG`) or of a fixed
surface: a rigid clamp is not a model of the bolted joint's bearing stresses, which this check does not
claim to resolve. A fixed region may widen its own zone (`Region.exclusion_m`): a rigid washer's rim is
singular over a zone that scales with the washer, not with the mesh. The raw peak is reported beside it, and
a peak on the rim of a sharp edge's zone is marked (`Peak.at_sharp_edge_zone`): the corner itself is not checked.

Refinement (`converge`) bisects the elements round the peaks and, given `submodel_buffer_m`, solves a refined
level only near them, every other node keeping the previous level's displacement (`Prescribed`).

Frames and units: whatever frame the surface mesh is in (for the knee parts the shank frame), SI units
(m, N, Pa).
"""

from __future__ import annotations

import functools
import logging
import math
import os
import pickle
import select
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.spatial import cKDTree
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import splu

from ..errors import GeometryError, ParameterError
from ..fsutil import clean_stale_temps, open_npz, replacing
from ..tolerances import DIVIDE_GUARD

#: free concave surface edges whose dihedral turn exceeds this are singular (the polygon edges of a
#: free bore of 24+ segments turn by 15 deg or less and are not; edges inside a region are not tested)
SHARP_EDGE_DEG = 20.0
#: shortest surface edge tet_mesh accepts [m]: tetgen ran 10+ min without end on a bracket whose 0.01 mm axle
#: fillet left edges of 1.3e-7 m (its designs' shortest edges are 6e-6 m at a 0.5 mm fillet, 2e-5 m without)
MIN_SURFACE_EDGE_M = 1e-6
#: wall time tetgen gets for one mesh before it is killed [s] (Linux: it runs in a forked child, so a stall or a
#: crash is a GeometryError, not a hung or dead worker). The level-0 meshes take 0.4-0.7 s, and a design whose
#: level-0 mesh has 254 k elements was meshed and refused (the element cap) in 9 s in all; the stalls seen ran 10+ min
TETGEN_TIMEOUT_S = 120.0
#: default exclusion radius around singular edges and fixed surfaces [m] (half the default 4 mm wall)
SINGULAR_RADIUS_M = 2.0e-3
#: voigt order of the stored stress components
VOIGT = ("xx", "yy", "zz", "yz", "xz", "xy")
COMPONENTS = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
#: accuracy contract of every solve (see the module docstring): relative residual of each solved column
RESIDUAL_RTOL = 1e-8
#: ... and the stress error it implies, relative to the peak von Mises stress of the solved load
STRESS_RTOL = 1e-5
#: a submodel's kept nodes are the previous model's own: found by position within this fraction of the part's size
NODE_MATCH_RTOL = 1e-9
#: double-precision refinement steps allowed to reach RESIDUAL_RTOL (a double factorisation needs 0 or 1)
MAX_REFINEMENT_STEPS = 3
#: preconditioned CG steps allowed on a single-precision factor before it is replaced by a double one
MAX_PCG_STEPS = 8
#: precision of the PARDISO factor ("single": half the factor's memory and 1.5-2x faster, then CG to the
#: residual contract; "double"). SuperLU always factorises in double precision.
PRECISIONS = ("single", "double")
#: ... and the one `ElasticModel` asks for
DEFAULT_PRECISION = "single"
#: factorisations of the stiffness ("auto" = PARDISO when pypardiso is installed, else SuperLU)
SOLVERS = ("auto", "pardiso", "superlu")
#: MKL PARDISO's iparm (1-based) for the SPD stiffness. With iparm(1) = 0 MKL takes its defaults for every
#: entry, among them 2 steps of iterative refinement inside every solve: `solve_rhs` already refines
#: itself, only when a column misses RESIDUAL_RTOL (a double-precision Cholesky needs none: residuals
#: of 1e-12 on the bracket), so those steps were 3 of every 4 back-substitutions (1.6 -> 0.4 CPU-s for the
#: bracket's 12 unit loads at level 0). The rest are MKL's defaults for mtype 2, spelled out.
PARDISO_IPARM = {1: 1,    # these values, not MKL's defaults
                 2: 2,    # nested-dissection ordering (METIS)
                 8: 0,    # no iterative refinement inside PARDISO (solve_rhs refines when needed)
                 10: 8,   # pivot perturbation 1e-8 (unused by a Cholesky of an SPD matrix)
                 11: 0,   # no scaling, 13: no weighted matching (both for unsymmetric matrices)
                 13: 0,
                 18: -1,  # report the factor's non-zeros in iparm(18)
                 21: 1,   # (symmetric indefinite pivoting: unused for mtype 2)
                 24: 0,   # classic parallel factorisation
                 27: 0,   # no matrix checker
                 35: 0}   # one-based indices (pypardiso passes them so)
#: guards process-wide state touched while meshing (fd 1, the skfem logger level), so
#: parts can be analysed in threads side by side
_PROCESS_STATE = threading.Lock()


# ------------------------------------------------------------------------------------------- meshing
def tet_mesh(surface: trimesh.Trimesh, max_edge_m: float | None = None, radius_edge_ratio: float = 2.0
             ) -> tuple[np.ndarray, np.ndarray]:
    """Quality tetrahedral mesh of a closed surface with tetgen.

    Args:
        surface: watertight triangle mesh [m].
        max_edge_m: cap on the tetrahedron size (volume of a regular tet of this edge); None = no cap.
        radius_edge_ratio: tetgen quality bound (-q).

    Returns:
        nodes (n, 3) [m], tets (m, 4) vertex indices, positively oriented.

    Raises:
        GeometryError: the surface is not watertight, or tetgen fails, crashes or stalls on it
            (`TETGEN_TIMEOUT_S`).
    """
    if not surface.is_watertight:
        raise GeometryError("FEA surface mesh is not watertight")
    shortest = float(surface.edges_unique_length.min())
    if shortest < MIN_SURFACE_EDGE_M:
        raise GeometryError(f"FEA surface has an edge of {shortest:.2g} m, below {MIN_SURFACE_EDGE_M:g} m: features "
                            "this small (e.g. a fillet of a few um) stall tetgen without end")
    # F (no face output): on a self-intersecting surface tetgen otherwise writes tetgen-tmpfile_skipped.face and
    # .node into the working directory (tetgen 0.8.4; nothing on success); with F it writes no file at all, and
    # the nodes and tets it returns are the same, so no chdir (process-wide, unsafe beside threaded workers)
    switches = f"pq{radius_edge_ratio:g}QF"
    if max_edge_m is not None:
        if not max_edge_m > 0:
            raise ParameterError(f"max_edge_m={max_edge_m!r} must be > 0")
        switches += f"a{max_edge_m ** 3 / (6 * math.sqrt(2)):.6e}"
    nodes, tets = _tetrahedralize(np.ascontiguousarray(surface.vertices, float),
                                  np.ascontiguousarray(surface.faces, np.int32), switches)
    used = np.unique(tets)
    if used.size != len(nodes):  # drop unused input points
        remap = np.full(len(nodes), -1)
        remap[used] = np.arange(used.size)
        nodes, tets = nodes[used], remap[tets]
    return nodes, _orient(nodes, tets)


def _tetgen_work(vertices: np.ndarray, faces: np.ndarray, switches: str) -> tuple[np.ndarray, np.ndarray]:
    """tetgen's nodes and tets of a closed surface (raises tetgen's RuntimeError)."""
    import tetgen

    nodes, tets, *_ = tetgen.TetGen(vertices, faces).tetrahedralize(switches=switches)
    return np.asarray(nodes, float), np.asarray(tets, np.int64)


def _tetrahedralize(vertices: np.ndarray, faces: np.ndarray, switches: str, timeout_s: float = TETGEN_TIMEOUT_S,
                    work: Callable = _tetgen_work) -> tuple[np.ndarray, np.ndarray]:
    """`work` (tetgen) on a surface, watched: on Linux in a forked child that gets `timeout_s` of wall time, so a
    stall or a crash of the native mesher is a one-line GeometryError naming it, and its C-level prints on fd 1
    stay out of the terminal table. Elsewhere, or when the fork fails, in this process (no watchdog).

    Raises:
        GeometryError: tetgen failed, crashed or did not finish within `timeout_s`.
    """
    import tetgen  # noqa: F401  imported before the fork: the child only runs it

    def failed(err: BaseException | str):
        return GeometryError(f"tetgen failed on the FEA surface: {err}")

    if not sys.platform.startswith("linux"):
        return _tetgen_here(vertices, faces, switches, work, failed)
    r, w = os.pipe()
    try:
        pid = os.fork()
    except OSError:  # e.g. no memory for the child's page tables: unwatched
        os.close(r)
        os.close(w)
        return _tetgen_here(vertices, faces, switches, work, failed)
    if pid == 0:  # the child: tetgen, its answer down the pipe, and out without running the parent's exit code
        try:
            # only the pipe and fds 0-2: a copy of another meshing thread's pipe end would hold back its EOF
            os.closerange(3, w)
            os.closerange(w + 1, os.sysconf("SC_OPEN_MAX"))
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            try:
                msg = pickle.dumps(("ok", *work(vertices, faces, switches)), protocol=pickle.HIGHEST_PROTOCOL)
            except RuntimeError as err:
                msg = pickle.dumps(("error", str(err)))
            except BaseException as err:  # noqa: BLE001 - reported by the parent
                msg = pickle.dumps(("error", f"{type(err).__name__}: {err}"))
            view = memoryview(msg)
            while view:
                view = view[os.write(w, view):]
        finally:
            os._exit(0)
    os.close(w)
    chunks, status = [], None
    deadline = time.monotonic() + timeout_s
    poll = select.poll()
    poll.register(r, select.POLLIN)
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise GeometryError(f"tetgen did not finish within {timeout_s:g} s on the FEA surface (stopped): a "
                                    "surface with features far smaller than the part can stall it")
            if poll.poll(max(1, math.ceil(1000 * left))):
                chunk = os.read(r, 1 << 20)
                if not chunk:
                    break
                chunks.append(chunk)
        status = os.waitpid(pid, 0)[1]
    finally:
        os.close(r)
        if status is None:  # timed out or interrupted: the child goes too
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        name = signal.Signals(os.WTERMSIG(status)).name
        raise GeometryError(f"tetgen crashed on the FEA surface ({name})")
    try:
        kind, *answer = pickle.loads(b"".join(chunks))
    except Exception as err:  # noqa: BLE001 - a child that exited without its answer
        raise failed(f"no answer from its process (exit status {os.WEXITSTATUS(status)}; {type(err).__name__})"
                     ) from None
    if kind != "ok":
        raise failed(answer[0])
    return answer[0], answer[1]


def _tetgen_here(vertices, faces, switches: str, work: Callable, failed: Callable) -> tuple[np.ndarray, np.ndarray]:
    """`work` in this process, with fd 1 sent to /dev/null for it (tetgen prints "parsing switches" and "success"
    from C)."""
    with _PROCESS_STATE:
        sys.stdout.flush()
        saved, devnull = os.dup(1), os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        try:
            return work(vertices, faces, switches)
        except RuntimeError as err:
            raise failed(err) from None
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            os.close(devnull)


def _orient(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    p = nodes[tets]
    vol = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])
    tets = tets.copy()
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    return tets


# ------------------------------------------------------------------------------------------- regions
@dataclass(frozen=True)
class Region:
    """A set of boundary triangles: those whose centroid lies in a ball, or in a cylinder shell.

    Attributes:
        name: label used for loads.
        centers_m: one or more centres [m] (ball centres, or points on cylinder axes).
        radius_m: ball radius, or outer radial distance from the axis [m].
        axis: cylinder axis (unit vector); None selects balls.
        half_length_m: cylinder half length along the axis from each centre [m].
        inner_radius_m: cylinder shell inner radial distance [m] (0 = full cylinder).
        exclusion_m: for a fixed region, the singular zone around its surface [m] when that is wider than
            the model's `singular_radius_m` (None = the model's). A rigid clamp's rim is singular over a
            zone that scales with the clamp, not with the mesh: a washer's is its outer radius (see
            `kneedesign.loads.check`).
    """

    name: str
    centers_m: tuple[tuple[float, float, float], ...]
    radius_m: float
    axis: tuple[float, float, float] | None = None
    half_length_m: float = math.inf
    inner_radius_m: float = 0.0
    exclusion_m: float | None = None

    @staticmethod
    def cylinder(name: str, centers_m, axis, radius_m: float, half_length_m: float = math.inf,
                 inner_radius_m: float = 0.0, exclusion_m: float | None = None) -> "Region":
        c = np.atleast_2d(np.asarray(centers_m, float))
        a = np.asarray(axis, float)
        a = a / np.linalg.norm(a)
        if exclusion_m is not None and not exclusion_m >= 0:
            raise ParameterError(f"exclusion_m={exclusion_m!r} must be >= 0 m")
        return Region(name, tuple(map(tuple, c.tolist())), float(radius_m), tuple(a.tolist()),
                      float(half_length_m), float(inner_radius_m),
                      None if exclusion_m is None else float(exclusion_m))

    @staticmethod
    def slab(name: str, point_m, normal, half_thickness_m: float) -> "Region":
        """Triangles whose centroid is within `half_thickness_m` of the plane through `point_m`."""
        return Region.cylinder(name, point_m, normal, math.inf, half_thickness_m)

    @staticmethod
    def ball(name: str, centers_m, radius_m: float) -> "Region":
        c = np.atleast_2d(np.asarray(centers_m, float))
        return Region(name, tuple(map(tuple, c.tolist())), float(radius_m))

    def select(self, points_m: np.ndarray) -> np.ndarray:
        """Boolean mask of the points (n, 3) inside the region."""
        pts = np.asarray(points_m, float)
        out = np.zeros(len(pts), bool)
        for c in np.asarray(self.centers_m, float):
            d = pts - c
            if self.axis is None:
                out |= np.einsum("ij,ij->i", d, d) <= self.radius_m ** 2
            else:
                a = np.asarray(self.axis)
                s = d @ a
                r = np.linalg.norm(d - s[:, None] * a, axis=1)
                out |= (np.abs(s) <= self.half_length_m) & (r <= self.radius_m) & (r >= self.inner_radius_m)
        return out


@dataclass(frozen=True)
class RegionLoad:
    """Force and moment applied on a region (any frame the mesh is in).

    Attributes:
        force_N: (3,) resultant force [N].
        moment_Nm: (3,) resultant moment about `point_m` [N m].
        point_m: moment reference point [m]; None = the region's area centroid.
    """

    force_N: tuple[float, float, float] = (0.0, 0.0, 0.0)
    moment_Nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    point_m: tuple[float, float, float] | None = None


def _axial_frame(point_m, axis, points_m: np.ndarray):
    """(unit axis, axial coordinates s from `point_m`, radial vectors, their lengths) of points about an axis."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    d = np.asarray(points_m, float) - np.asarray(point_m, float)
    s = d @ a
    radial = d - s[:, None] * a
    return a, s, radial, np.linalg.norm(radial, axis=1)


@dataclass(frozen=True)
class Cylinder:
    """The true (parametric) surface of a faceted cylindrical face, for refinement to land nodes on.

    A `segments`-gon prism stands for a circular cylinder: its facet vertices lie on the circle, its chords
    inside it. Boundary nodes that bisection creates on such facets (radial distance between the chord's
    r cos(pi / segments) and r, within the axial extent) are moved radially onto the circle, so refinement
    converges to the cylinder and not to the polygon, whose vertices are weak re-entrant corners on a
    concave face (a hole) that a fine enough mesh resolves as stress peaks.

    Attributes:
        point_m: a point on the axis [m].
        axis: axis direction.
        radius_m: true radius [m].
        segments: polygon segments per full circle of the faceting.
        half_length_m: axial half extent from `point_m` [m] (inf = unbounded).
    """

    point_m: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius_m: float
    segments: int
    half_length_m: float = math.inf

    def _frame(self, points_m: np.ndarray):
        return _axial_frame(self.point_m, self.axis, points_m)

    def on_facets(self, points_m: np.ndarray, tol_m: float = 1e-7) -> np.ndarray:
        """Mask of the points between the polygon's chords and the circle, within the axial extent."""
        _, s, _, r = self._frame(points_m)
        chord = self.radius_m * math.cos(math.pi / self.segments)
        return (r >= chord - tol_m) & (r <= self.radius_m + tol_m) & (np.abs(s) <= self.half_length_m + tol_m)

    def facet_like(self, centroids_m: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Mask of the surface triangles that a radial move keeps on their face: facets of this cylinder
        (normal within 1.5 segment angles of radial) and faces normal to its axis (end faces)."""
        a, _, radial, r = self._frame(centroids_m)
        along = np.abs(normals @ a)
        radial_cos = np.abs(np.einsum("ij,ij->i", normals, radial)) / np.maximum(r, DIVIDE_GUARD)
        return (along > 0.999) | ((along < 0.05) & (radial_cos >= math.cos(1.5 * math.pi / self.segments)))

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """The points moved radially onto the circle."""
        _, _, radial, r = self._frame(points_m)
        return np.asarray(points_m, float) + radial * (self.radius_m / np.maximum(r, DIVIDE_GUARD) - 1.0)[:, None]


@dataclass(frozen=True)
class Torus:
    """The true surface of a faceted quarter-torus fillet (a quarter circle revolved about an axis), for refinement
    to land nodes on, like `Cylinder`.

    The tube circle's centre runs round the axis at `major_m` from it, through `point_m`; the fillet is the
    quarter of the tube with r >= major_m and s >= 0 (s: along `axis` from `point_m`). Its facets are
    `segments` per turn round the axis and `arc_segments` along the quarter: a point on them lies inside the
    tube circle by at most both polygons' sagittas, and moves onto it along the tube circle's radius.

    Attributes:
        point_m: the tube circle's centre on the axis [m].
        axis: axis direction.
        major_m: distance of the tube circle's centre from the axis [m].
        radius_m: the fillet (tube) radius [m].
        segments: facets per turn round the axis.
        arc_segments: facets along the quarter circle.
    """

    point_m: tuple[float, float, float]
    axis: tuple[float, float, float]
    major_m: float
    radius_m: float
    segments: int
    arc_segments: int

    def _frame(self, points_m: np.ndarray):
        """(axis, radial unit vectors, tube-plane offsets (dr, ds) from the tube circle's centre, their length)."""
        a, s, radial, r = _axial_frame(self.point_m, self.axis, points_m)
        u = radial / np.maximum(r, DIVIDE_GUARD)[:, None]
        dr, ds = r - self.major_m, s
        return a, u, dr, ds, np.hypot(dr, ds)

    def on_facets(self, points_m: np.ndarray, tol_m: float = 1e-7) -> np.ndarray:
        """Mask of the points of the fillet's quarter between its facets and the true surface."""
        _, _, dr, ds, rho = self._frame(points_m)
        sagitta = ((self.major_m + self.radius_m) * (1.0 - math.cos(math.pi / self.segments))
                   + self.radius_m * (1.0 - math.cos(math.pi / (4 * self.arc_segments))))
        return ((rho >= self.radius_m - sagitta - tol_m) & (rho <= self.radius_m + tol_m)
                & (dr >= -tol_m) & (ds >= -tol_m))

    def facet_like(self, centroids_m: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Mask of the surface triangles that a move along the tube's radius keeps on their face: facets of the
        fillet (normal within two facet angles of the tube's) and faces normal to the axis (the face it runs into)."""
        a, u, dr, ds, rho = self._frame(centroids_m)
        tube = (dr / np.maximum(rho, DIVIDE_GUARD))[:, None] * u + (ds / np.maximum(rho, DIVIDE_GUARD))[:, None] * a
        angle = 2.0 * max(math.pi / self.segments, math.pi / (2 * self.arc_segments))
        return (np.abs(normals @ a) > 0.999) | (np.abs(np.einsum("ij,ij->i", normals, tube)) >= math.cos(angle))

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """The points moved along the tube circle's radius onto the torus."""
        a, u, dr, ds, rho = self._frame(points_m)
        k = self.radius_m / np.maximum(rho, DIVIDE_GUARD)
        return (np.asarray(self.point_m, float) + (ds * k)[:, None] * a + (self.major_m + dr * k)[:, None] * u)


def von_mises(s: np.ndarray) -> np.ndarray:
    """Von Mises stress of voigt stresses (..., 6) [Pa]."""
    xx, yy, zz, yz, xz, xy = np.moveaxis(s, -1, 0)
    return np.sqrt(np.maximum(0.5 * ((xx - yy) ** 2 + (yy - zz) ** 2 + (zz - xx) ** 2)
                              + 3.0 * (yz ** 2 + xz ** 2 + xy ** 2), 0.0))


#: (5, 6) A with von_mises(s) = |A s| for Voigt s (xx, yy, zz, yz, xz, xy): von Mises squared is 3/2 |dev s|^2
#: over the normal stresses (the deviatoric plane's orthonormal basis (1, -1, 0)/sqrt 2 and (1, 1, -2)/sqrt 6,
#: scaled by sqrt(3/2)) plus 3 times each shear squared, so a stress known by its projections needs only their norm
VON_MISES_BASIS = np.array([[math.sqrt(3) / 2, -math.sqrt(3) / 2, 0.0, 0.0, 0.0, 0.0],
                            [0.5, 0.5, -1.0, 0.0, 0.0, 0.0],
                            [0.0, 0.0, 0.0, math.sqrt(3), 0.0, 0.0],
                            [0.0, 0.0, 0.0, 0.0, math.sqrt(3), 0.0],
                            [0.0, 0.0, 0.0, 0.0, 0.0, math.sqrt(3)]])
VON_MISES_BASIS.flags.writeable = False


def _norm_last(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...i,...i->...", x, x))


# ------------------------------------------------------------------------------------------- unit stresses
@dataclass(frozen=True, eq=False)
class UnitStresses:
    """What a load case needs from a solved model: the stress of every unit load component.

    Attributes:
        nodes_m: (n, 3) mesh vertices [m].
        tets: (m, 4) vertex indices.
        region_names: the load regions, in order.
        region_centroids_m: (r, 3) area centroids (the unit moments act about these).
        unit_stress_pa: (6 r, m, 4, 6) voigt stress at the four vertices of each element for a unit
            force [1 N] / moment [1 N m] component, components ordered Fx Fy Fz Mx My Mz per region.
        excluded: (m,) elements near singular edges, left out of the peak.
        singular_radius_m: exclusion radius used.
        edge_zone: (m,) the excluded elements near a free sharp concave edge (a re-entrant corner of the part's
            own geometry, not a region's rim), or None when not known.
    """

    nodes_m: np.ndarray
    tets: np.ndarray
    region_names: tuple[str, ...]
    region_centroids_m: np.ndarray
    unit_stress_pa: np.ndarray
    excluded: np.ndarray
    singular_radius_m: float
    edge_zone: np.ndarray | None = None

    @property
    def n_elements(self) -> int:
        return int(len(self.tets))

    @functools.cached_property
    def _rim_vertices(self) -> np.ndarray:
        """(n,) bool: the vertices of an element excluded round a sharp concave edge (`edge_zone`): a peak on one
        is on the rim of that zone."""
        rim = np.zeros(len(self.nodes_m), bool)
        if self.edge_zone is not None:
            rim[self.tets[np.asarray(self.edge_zone, bool)].ravel()] = True
        return rim

    @functools.cached_property
    def _deviatoric(self) -> np.ndarray:
        """(6 r, m 4 5) the unit stresses projected by `VON_MISES_BASIS`: a case's von Mises stress is the norm
        of its weighted sum, half the work of forming the stress and von Mises of it (computed once, on use)."""
        u = self.unit_stress_pa
        return np.matmul(u.reshape(len(u), -1, 6), VON_MISES_BASIS.T).reshape(len(u), -1)

    def coefficients(self, loads: Mapping[str, RegionLoad]) -> np.ndarray:
        """Unit-component weights (6 r,) of a load case {region name: RegionLoad}."""
        unknown = set(loads) - set(self.region_names)
        if unknown:
            raise ParameterError(f"load on unknown region {sorted(unknown)[0]!r}; regions: {', '.join(self.region_names)}")
        c = np.zeros(6 * len(self.region_names))
        for i, name in enumerate(self.region_names):
            ld = loads.get(name)
            if ld is None:
                continue
            f = np.asarray(ld.force_N, float)
            m = np.asarray(ld.moment_Nm, float)
            if ld.point_m is not None:  # moment about the centroid: M_c = M_p + (p - c) x F
                m = m + np.cross(np.asarray(ld.point_m, float) - self.region_centroids_m[i], f)
            c[6 * i:6 * i + 3] = f
            c[6 * i + 3:6 * i + 6] = m
        return c

    def stress(self, coeffs: np.ndarray) -> np.ndarray:
        """(m, 4, 6) voigt stress [Pa] of the load with unit weights `coeffs` (6 r,)."""
        return np.tensordot(np.asarray(coeffs, float), self.unit_stress_pa, axes=(0, 0))

    def von_mises_vertices(self, coeffs: np.ndarray) -> np.ndarray:
        """(m, 4) von Mises stress [Pa] at each element's vertices."""
        return von_mises(self.stress(coeffs))

    def von_mises_many(self, coeffs: np.ndarray) -> np.ndarray:
        """(n_cases, m) element-maximum von Mises stress for a batch of weight vectors (n_cases, 6 r)."""
        c = np.atleast_2d(np.asarray(coeffs, float))
        return _norm_last((c @ self._deviatoric).reshape(len(c), self.n_elements, 4, 5)).max(axis=2)

    def peak(self, coeffs: np.ndarray) -> "Peak":
        """Peak von Mises away from singular edges, its location, and the raw peak."""
        return self.peaks(np.atleast_2d(coeffs))[0]

    def peaks(self, coeffs: np.ndarray, batch: int = 8) -> list["Peak"]:
        """`peak` of each weight vector of a batch (n_cases, 6 r): one matrix product per `batch` cases."""
        C = np.atleast_2d(np.asarray(coeffs, float))
        drop = self.excluded if np.any(~self.excluded) else np.zeros_like(self.excluded)
        out = []
        for lo in range(0, len(C), batch):
            vm = _norm_last((C[lo:lo + batch] @ self._deviatoric).reshape(-1, self.n_elements, 4, 5))  # (k, m, 4)
            raw = vm.reshape(len(vm), -1).max(axis=1, initial=0.0)
            vm[:, drop] = -1.0
            best = np.argmax(vm.reshape(len(vm), -1), axis=1)
            for k, i in enumerate(best):
                e, q = divmod(int(i), 4)
                out.append(Peak(float(vm[k, e, q]), self.nodes_m[self.tets[e, q]].copy(), float(raw[k]), e,
                                bool(self._rim_vertices[self.tets[e, q]])))
        return out

    def transformed(self, rotation: np.ndarray, offset_m: np.ndarray) -> "UnitStresses":
        """The same part placed by x -> R x + t: nodes, centroids, stress tensors and the unit components
        (a unit force along a new axis j is sum_k R_jk times the old unit force k) all move with it."""
        R = np.asarray(rotation, float)
        t = np.asarray(offset_m, float)
        n_reg = len(self.region_names)
        S = self.unit_stress_pa.reshape(n_reg, 2, 3, self.n_elements, 4, 6)
        S = np.einsum("jk,rpkeqv->rpjeqv", R, S)  # mix the components of each force and moment triple
        T = _voigt_to_tensor(S)
        T = np.einsum("ia,...ab,jb->...ij", R, T, R)
        return UnitStresses(self.nodes_m @ R.T + t, self.tets, self.region_names, self.region_centroids_m @ R.T + t,
                            _tensor_to_voigt(T).reshape(self.unit_stress_pa.shape), self.excluded,
                            self.singular_radius_m, self.edge_zone)

    # --- cache -------------------------------------------------------------------------------
    def rounded(self) -> "UnitStresses":
        """The same with the stresses rounded to float32, as `save`/`load` keep them (so a fresh and a
        cached result agree to the last digit)."""
        return UnitStresses(self.nodes_m, self.tets, self.region_names, self.region_centroids_m,
                            self.unit_stress_pa.astype(np.float32).astype(float), self.excluded,
                            self.singular_radius_m, self.edge_zone)

    def save(self, path, previous: Sequence["UnitStresses"] = (), **meta) -> None:
        """Write to an .npz (stress as float32) atomically; `meta` entries are stored as strings. `previous`: the
        coarser levels of the same refinement (`Converged.previous`), kept beside it for `load_previous`."""
        # a pid-named temporary (fsutil): a killed load check's leftover is removed by the next save here
        clean_stale_temps(Path(path).parent)
        levels = {}
        for i, u in enumerate(previous):
            if u.region_names != self.region_names:
                raise ValueError("a previous level has other load regions")
            levels.update({f"previous{i}_nodes_m": u.nodes_m, f"previous{i}_tets": u.tets,
                           f"previous{i}_unit_stress_pa": u.unit_stress_pa.astype(np.float32),
                           f"previous{i}_excluded": u.excluded,
                           **({} if u.edge_zone is None else {f"previous{i}_edge_zone": u.edge_zone})})
        with replacing(path, ".tmp.npz") as tmp:
            np.savez(tmp, nodes_m=self.nodes_m, tets=self.tets, region_names=np.array(self.region_names),
                     region_centroids_m=self.region_centroids_m,
                     unit_stress_pa=self.unit_stress_pa.astype(np.float32), excluded=self.excluded,
                     singular_radius_m=self.singular_radius_m, **levels,
                     **({} if self.edge_zone is None else {"edge_zone": self.edge_zone}),
                     **{f"meta_{k}": np.array(str(v)) for k, v in meta.items()})

    @staticmethod
    def load(path) -> tuple["UnitStresses", dict[str, str]]:
        with open_npz(path) as z:
            us = UnitStresses(z["nodes_m"], z["tets"], tuple(str(x) for x in z["region_names"]),
                              z["region_centroids_m"], z["unit_stress_pa"].astype(float), z["excluded"],
                              float(z["singular_radius_m"]), z["edge_zone"] if "edge_zone" in z.files else None)
            meta = {k[5:]: str(z[k]) for k in z.files if k.startswith("meta_")}
        return us, meta

    def load_previous(self, path) -> list["UnitStresses"]:
        """The coarser levels `save` kept beside this one in `path` (newest first; [] for none)."""
        out = []
        with open_npz(path) as z:
            while f"previous{len(out)}_tets" in z.files:
                k = f"previous{len(out)}"
                out.append(UnitStresses(z[f"{k}_nodes_m"], z[f"{k}_tets"], self.region_names, self.region_centroids_m,
                                        z[f"{k}_unit_stress_pa"].astype(float), z[f"{k}_excluded"],
                                        self.singular_radius_m,
                                        z[f"{k}_edge_zone"] if f"{k}_edge_zone" in z.files else None))
        return out


def _voigt_to_tensor(v: np.ndarray) -> np.ndarray:
    xx, yy, zz, yz, xz, xy = np.moveaxis(v, -1, 0)
    return np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)], -2)


def _tensor_to_voigt(t: np.ndarray) -> np.ndarray:
    return np.stack([t[..., 0, 0], t[..., 1, 1], t[..., 2, 2], t[..., 1, 2], t[..., 0, 2], t[..., 0, 1]], -1)


@dataclass(frozen=True)
class Peak:
    """Peak von Mises stress of one load case."""

    von_mises_pa: float          # away from singular edges
    location_m: np.ndarray       # where (a mesh vertex) [m]
    raw_von_mises_pa: float      # over every element
    element: int
    #: the peak is at a vertex of an element excluded round a sharp concave edge of the part (UnitStresses.edge_zone):
    #: on that zone's rim, so the stress rises into it and the re-entrant corner's own peak is not checked
    at_sharp_edge_zone: bool = False


# ------------------------------------------------------------------------------------------- model
@dataclass(frozen=True)
class Prescribed:
    """A local solve of an `ElasticModel` (a submodel): only the stiffness of `elements` is assembled, only
    the P2 nodes all of whose elements are among them are solved for, and every other node keeps the
    displacement of a previous model of the same part at the same place (its unit-load columns, in
    `ElasticModel.unit_rhs`'s order). Exact on the nodes it solves for, given the others: the equations of
    those nodes involve only their own elements. `converge` uses it on a refinement level, where the nodes away
    from the refined elements are the previous level's own."""

    elements: np.ndarray            # (m,) bool over the new model's elements
    dof_locations_m: np.ndarray     # (n, 3) the previous model's P2 node positions
    displacement: np.ndarray        # (3 n, 6 r) the previous model's unit displacements


class ElasticModel:
    """P2 linear-elastic model of one part with clamped and loaded boundary regions.

    Builds the mesh objects, assembles and factorises the stiffness once, and solves for every unit
    load component. State: the factorisation (reused by `solve_rhs`) and the unit fields.

    Args:
        nodes_m, tets: tetrahedral mesh [m] (e.g. from `tet_mesh`).
        youngs_modulus_pa, poisson_ratio: isotropic material.
        fixed: regions clamped in all three directions.
        loaded: regions that carry loads (6 unit components each).
        singular_radius_m: exclusion radius around singular edges for the peak stress [m].
        solver: factorisation, one of SOLVERS.
        precision: of a PARDISO factorisation, one of PRECISIONS (the solve meets the same contract).
        prescribed: solve only part of the mesh, the rest as a previous model left it (see `Prescribed`).

    Raises:
        GeometryError: a region selects no boundary triangle, or the model is not held (singular).
    """

    def __init__(self, nodes_m: np.ndarray, tets: np.ndarray, youngs_modulus_pa: float, poisson_ratio: float,
                 fixed: Sequence[Region], loaded: Sequence[Region], singular_radius_m: float = SINGULAR_RADIUS_M,
                 solver: str = "auto", precision: str = DEFAULT_PRECISION, prescribed: Prescribed | None = None):
        from skfem import ElementTetP2

        if not (youngs_modulus_pa > 0 and -1 < poisson_ratio < 0.5):
            raise ParameterError(f"material E={youngs_modulus_pa!r} Pa, nu={poisson_ratio!r}: need E > 0, -1 < nu < 0.5")
        self.timings: dict[str, float] = {}
        t0 = time.perf_counter()
        self.nodes_m = np.asarray(nodes_m, float)
        self.tets = _orient(self.nodes_m, np.asarray(tets, np.int64))
        self.mesh = _skfem_mesh(self.nodes_m, self.tets)
        self.element = ElementTetP2()
        self.E, self.nu = float(youngs_modulus_pa), float(poisson_ratio)
        self.lam = self.E * self.nu / ((1 + self.nu) * (1 - 2 * self.nu))
        self.mu = self.E / (2 * (1 + self.nu))
        self.fixed = tuple(fixed)
        self.loaded = tuple(loaded)
        self.singular_radius_m = float(singular_radius_m)
        self.solver = solver
        if precision not in PRECISIONS:
            raise ParameterError(f"precision={precision!r} is not valid: one of {', '.join(PRECISIONS)}")
        self.precision = precision
        self.prescribed = prescribed
        if prescribed is not None and np.shape(prescribed.elements) != (len(self.tets),):
            raise ValueError(f"prescribed.elements has shape {np.shape(prescribed.elements)}, not ({len(self.tets)},)")
        self._boundary()
        self.timings["mesh"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self._assemble()
        self.timings["assemble"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self._factorise()
        self.timings["factorise"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self._unit_solutions()
        self.timings["solve"] = time.perf_counter() - t0 - self.timings["stress"]

    # --- set-up ------------------------------------------------------------------------------
    @property
    def n_elements(self) -> int:
        return int(len(self.tets))

    @property
    def n_dofs(self) -> int:
        return 3 * self.n_nodes

    def _boundary(self) -> None:
        m = self.mesh
        bf = m.boundary_facets()
        tri = m.facets[:, bf].T.copy()
        el = m.f2t[0, bf]
        p = self.nodes_m
        opp = self.tets[el].sum(axis=1) - tri.sum(axis=1)  # the vertex of the tet not on the facet
        n = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
        inward = np.einsum("ij,ij->i", n, p[opp] - p[tri[:, 0]]) > 0
        tri[inward] = tri[inward][:, [0, 2, 1]]
        self.boundary_facets = bf
        self.boundary_tris = tri
        cen = p[tri].mean(axis=1)
        self.region_facets: dict[str, np.ndarray] = {}
        names = [r.name for r in self.fixed + self.loaded]
        if len(set(names)) != len(names):
            raise ParameterError(f"region names must be unique: {', '.join(names)}")
        for r in self.fixed + self.loaded:
            mask = r.select(cen)
            if not mask.any():
                raise GeometryError(f"region {r.name!r} selects no surface of the FEA mesh")
            self.region_facets[r.name] = np.flatnonzero(mask)

    def _scalar_basis(self):
        """The scalar P2 basis: its DOF numbering, facet DOFs and probes (one quadrature point: the
        stiffness and the stresses do not integrate through it)."""
        from skfem import Basis

        return Basis(self.mesh, self.element, intorder=1)

    def _assemble(self) -> None:
        b = self._scalar_basis()
        self.basis = b
        self.n_nodes = int(b.N)
        self.element_dofs = np.asarray(b.element_dofs.T, np.int64)  # (m, 10) scalar P2 node numbers
        # affine tetrahedra: grad_x phi_a = J^-T grad_X phi_a, and the reference products of the (linear) P2
        # gradients integrate exactly, so T[e, p, i, j] = int dphi_a/dx_i dphi_b/dx_j dV over the node pairs
        # p = (a <= b) is det J_e sum_kl R[p, k, l] Jinv_e[k, i] Jinv_e[l, j]: one small product per element
        R, _ = _p2_reference_tables()
        Jinv, det = _affine_inverse(self.nodes_m, self.tets)
        self._Jinv = Jinv  # every element's (the stresses), the stiffness of the solved ones only
        dofs = self.element_dofs
        if self.prescribed is not None:
            solved = np.flatnonzero(self.prescribed.elements)
            Jinv, det, dofs = Jinv[solved], det[solved], dofs[solved]
        ne, P = len(dofs), len(R)
        H = ((Jinv[:, :, None, :, None] * Jinv[:, None, :, None, :]) * det[:, None, None, None, None]).reshape(ne, 9, 9)
        # K_(ai)(bj) = lam T_aibj + mu T_ajbi + mu delta_ij sum_k T_akbk; T_ajbi takes R's transpose (k <-> l).
        # Each block goes to its global (min, max) node pair; where that swaps a and b the block is the
        # transpose, i.e. lam and mu trade places: both are one product, and the swapped pairs take the second
        RT = R.transpose(0, 2, 1)
        Ke = np.matmul((self.lam * R + self.mu * RT).reshape(P, 9), H)  # (m, P, 9)
        pa, pb = np.triu_indices(dofs.shape[1])
        swap = dofs[:, pa] > dofs[:, pb]
        np.copyto(Ke, np.matmul((self.lam * RT + self.mu * R).reshape(P, 9), H), where=swap[..., None])
        Ke = Ke.reshape(ne, P, 3, 3)
        trace = self.mu * (H[:, :, [0, 4, 8]].sum(axis=2) @ R.reshape(P, 9).T)  # mu sum_k T_akbk, (m, P)
        del H
        for i in range(3):
            Ke[..., i, i] += trace
        self.K_upper = _block_csr_upper(dofs, Ke, self.n_nodes)
        n = self.n_dofs
        # fixed DOFs: every P2 node on a fixed facet
        fixed_nodes = []
        for r in self.fixed:
            fixed_nodes.append(b.get_dofs(facets=self.boundary_facets[self.region_facets[r.name]]).all())
        fixed_nodes = np.unique(np.concatenate(fixed_nodes)) if fixed_nodes else np.zeros(0, int)
        is_fixed = np.zeros(n, bool)
        is_fixed[(3 * fixed_nodes[:, None] + np.arange(3)).ravel()] = True
        self.fixed_nodes = fixed_nodes
        if self.prescribed is not None:
            is_fixed |= self._prescribe()
        self.free = np.flatnonzero(~is_fixed)
        # load moments per region: m0 = int phi dA, m1_j = int phi x_j dA (scalar P2 node vectors)
        from skfem import FacetBasis, LinearForm, asm

        @LinearForm
        def f0(v, w):
            return v

        fx = [LinearForm(lambda v, w, j=j: v * w.x[j]) for j in range(3)]

        self.region_props: dict[str, dict] = {}
        X = b.doflocs.T  # (N, 3) P2 node coordinates
        for r in self.loaded:
            fb = FacetBasis(self.mesh, self.element, facets=self.boundary_facets[self.region_facets[r.name]],
                            intorder=3)
            m0 = asm(f0, fb)
            m1 = np.stack([asm(fx[j], fb) for j in range(3)], axis=1)  # (N, 3)
            A = float(m0.sum())
            c = m1.sum(axis=0) / A
            Sxx = X.T @ m1  # int x_i x_j dA (P2 interpolates x exactly)
            S = 0.5 * (Sxx + Sxx.T) - A * np.outer(c, c)
            J = np.trace(S) * np.eye(3) - S
            self.region_props[r.name] = {"area_m2": A, "centroid_m": c, "J_m4": J, "m0": m0, "m1": m1}

    def _prescribe(self) -> np.ndarray:
        """Set `_prescribed_u` (n_dofs, 6 r): the previous model's unit displacements at every node of an element
        not solved for (found by position: they are that model's nodes), zero elsewhere; return those DOFs."""
        p = self.prescribed
        kept = np.zeros(self.n_nodes, bool)
        kept[self.element_dofs[~np.asarray(p.elements, bool)].ravel()] = True
        idx = np.flatnonzero(kept)
        old = np.asarray(p.dof_locations_m, float).reshape(-1, 3)
        U_old = np.asarray(p.displacement, float)
        if U_old.shape != (3 * len(old), 6 * len(self.loaded)):
            raise ValueError(f"prescribed.displacement has shape {U_old.shape}, not ({3 * len(old)}, "
                             f"{6 * len(self.loaded)}): one column per unit component of each loaded region")
        d, j = cKDTree(old).query(self.basis.doflocs.T[idx]) if len(idx) else (np.zeros(0), np.zeros(0, int))
        tol = NODE_MATCH_RTOL * float(np.ptp(old, axis=0).max())
        if len(idx) and float(d.max()) > tol:
            raise ValueError(f"prescribed: {int(np.sum(d > tol))} nodes of the elements not solved for are not "
                             f"nodes of the previous model (up to {float(d.max()):.3g} m away)")
        P = np.zeros((self.n_nodes, 3, U_old.shape[1]))
        P[idx] = U_old.reshape(len(old), 3, -1)[j]
        self._prescribed_u = P.reshape(self.n_dofs, -1)
        out = np.zeros(self.n_dofs, bool)
        out[(3 * idx[:, None] + np.arange(3)).ravel()] = True
        return out

    def _factorise(self) -> None:
        self._Kff_upper = self.K_upper[self.free][:, self.free].tocsr()  # still upper: `free` is sorted
        if self.prescribed is None:  # (a submodel is held by its prescribed nodes)
            self._check_held()
        # a fixed node has all three DOFs fixed, so the free DOFs come in whole nodes
        self.factor = SpdFactor(self._Kff_upper, self.solver, upper=True, precision=self.precision, node_dofs=3)

    @property
    def _Kff(self) -> sp.csr_matrix:
        """The free-DOF stiffness, both triangles (built on demand; the model keeps the upper one)."""
        return _symmetric_from_upper(self._Kff_upper)

    def _check_held(self) -> None:
        """Raise unless the fixed nodes pin every face-connected piece of the mesh (3 non-collinear nodes).

        Every DOF of a fixed node is clamped, so a piece is held exactly when its fixed nodes are not all on
        one line; otherwise the stiffness is singular (a rigid motion costs no energy).
        """
        t = self.tets
        _, inv = np.unique(_face_keys(_tet_faces(t), len(self.nodes_m)), return_inverse=True)
        m = len(t)
        owner = np.tile(np.arange(m), 4)
        # elements sharing a face are connected: element -> face incidence, then element-element graph
        inc = sp.csr_matrix((np.ones(4 * m), (owner, inv.ravel())), shape=(m, int(inv.max()) + 1))
        n_pieces, piece = connected_components(inc @ inc.T, directed=False)
        node_piece = np.full(len(self.nodes_m), -1)
        node_piece[t.ravel()] = np.repeat(piece, 4)
        fixed = self.fixed_nodes[self.fixed_nodes < len(self.nodes_m)]  # vertex nodes (P2 edge nodes follow)
        size = float(np.ptp(self.nodes_m, axis=0).max())
        for k in range(n_pieces):
            p = self.nodes_m[fixed[node_piece[fixed] == k]]
            sv = np.linalg.svd(p - p.mean(axis=0), compute_uv=False) if len(p) >= 3 else np.zeros(2)
            if sv[1] <= 1e-9 * size * math.sqrt(max(len(p), 1)):
                what = "no fixed region touches" if len(p) == 0 else "the fixed nodes lie on one line in"
                raise GeometryError(f"FEA stiffness is singular: {what} piece {k + 1} of {n_pieces} of the mesh "
                                    f"({int(np.sum(piece == k))} elements); is the fixed region holding the part?")

    def unit_rhs(self) -> np.ndarray:
        """(n_dofs, 6 r) load vectors of the unit components of every loaded region."""
        cols = []
        for r in self.loaded:
            pr = self.region_props[r.name]
            m0, m1, c, A = pr["m0"], pr["m1"], pr["centroid_m"], pr["area_m2"]
            Jinv = np.linalg.pinv(pr["J_m4"])
            for k in range(3):  # unit force: uniform traction e_k / A
                f = np.zeros((self.n_nodes, 3))
                f[:, k] = m0 / A
                cols.append(f.ravel())
            rel = m1 - np.outer(m0, c)  # int phi (x - c) dA
            for k in range(3):  # unit moment: t = w x (x - c), J w = e_k
                w = Jinv[:, k]
                W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
                cols.append((rel @ W.T).ravel())
        return np.stack(cols, axis=1)

    def solve_rhs(self, F: np.ndarray) -> np.ndarray:
        """Displacements (n_dofs, k) for load vectors F (n_dofs, k), reusing the factorisation.

        Each column meets the accuracy contract (module docstring): relative residual <= RESIDUAL_RTOL.

        Raises:
            GeometryError: the residual stays above RESIDUAL_RTOL after MAX_REFINEMENT_STEPS steps.
        """
        F = np.asarray(F, float).reshape(self.n_dofs, -1)
        U = np.zeros_like(F)
        b = np.ascontiguousarray(F[self.free])
        scale = np.maximum(np.linalg.norm(b, axis=0), DIVIDE_GUARD)
        if self.factor.precision == "single":
            x, residual = self._pcg(b, scale)
            if x is not None:
                self.last_residual = residual
                U[self.free] = x
                return U
            # not within MAX_PCG_STEPS: factorise in double precision and refine as below
            self.factor = SpdFactor(self._Kff_upper, self.solver, upper=True, precision="double", node_dofs=3)
        x = self.factor.solve(b)
        previous = math.inf
        for step in range(MAX_REFINEMENT_STEPS + 1):
            r = b - _symmetric_product(self._Kff_upper, x)
            residual = np.linalg.norm(r, axis=0) / scale
            worst = float(residual.max(initial=0.0))
            ok = bool(np.all(np.isfinite(x))) and worst <= RESIDUAL_RTOL
            # stop when done, out of steps, or stagnating at the rounding floor of computing r itself
            if ok or step == MAX_REFINEMENT_STEPS or not worst < 0.5 * previous:
                break
            previous = worst
            x += self.factor.solve(r)
        if not ok:
            raise GeometryError(f"FEA solve did not converge: relative residual {float(np.nanmax(residual)):.2g} "
                                f"after {step} double-precision refinement steps (needs "
                                f"<= {RESIDUAL_RTOL:g}); the stiffness is too badly conditioned ({self.factor.name}, "
                                f"{self.n_elements} elements: slivers or a nearly detached piece?)")
        self.last_residual = residual
        U[self.free] = x
        return U

    def _pcg(self, b: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
        """Conjugate gradients on every column of b at once from x = 0, preconditioned by the single-precision
        factor (flexible: the Polak-Ribiere step, as the float32 back-substitution is not exactly linear).
        Returns (x, relative residuals), x None when a column misses RESIDUAL_RTOL after MAX_PCG_STEPS steps.
        On the bracket: 8e-3, 7e-6, 5e-10 after 1, 2, 3 steps, one back-substitution each."""
        K = self._Kff_upper
        x = np.zeros_like(b)
        r = b.copy()
        z = self.factor.solve(r)
        p = z.copy()
        rz = np.einsum("ij,ij->j", r, z)
        self.pcg_steps = 0
        for _ in range(MAX_PCG_STEPS):
            self.pcg_steps += 1
            q = _symmetric_product(K, p)
            pq = np.einsum("ij,ij->j", p, q)
            alpha = np.where(pq > 0, rz / np.where(pq > 0, pq, 1.0), 0.0)
            x += p * alpha
            r_new = r - q * alpha
            residual = np.linalg.norm(r_new, axis=0) / scale
            # a tenth of the contract on the recurrence, so that the true residual below meets it with room
            active = residual > 0.1 * RESIDUAL_RTOL
            if not active.any():
                break
            z_new = self.factor.solve(r_new)
            beta = np.einsum("ij,ij->j", z_new, r_new - r) / np.where(rz != 0, rz, 1.0)
            r, z = r_new, z_new
            p = (z + p * beta) * active  # a converged column stops moving
            rz = np.einsum("ij,ij->j", r, z)
        # the contract is on the true residual (the recurrence drifts from it by rounding)
        residual = np.linalg.norm(b - _symmetric_product(K, x), axis=0) / scale
        ok = bool(np.all(np.isfinite(x))) and float(residual.max(initial=0.0)) <= RESIDUAL_RTOL
        return (x if ok else None), residual

    def _unit_solutions(self) -> None:
        if self.prescribed is None:
            self.unit_displacement = self.solve_rhs(self.unit_rhs())  # (n_dofs, 6 r)
        else:  # the solved nodes' equations with the prescribed ones moved to the right-hand side
            P = self._prescribed_u
            self.unit_displacement = self.solve_rhs(self.unit_rhs() - _symmetric_product(self.K_upper, P)) + P
        t0 = time.perf_counter()
        # gradients of the P2 basis at the element's vertices: grad_x phi_a = J^-T grad_X phi_a
        _, Dv = _p2_reference_tables()
        self._grad_vertices = np.matmul(Dv.reshape(40, 3), self._Jinv).reshape(-1, 4, 10, 3)  # (m, 4, 10, 3)
        self.unit_stress_pa = self.stress_from_displacement(self.unit_displacement)
        self.excluded = self._singular_elements()
        self.timings["stress"] = time.perf_counter() - t0

    def stress_from_displacement(self, U: np.ndarray) -> np.ndarray:
        """Voigt stress (k, m, 4, 6) [Pa] at element vertices for displacement columns U (n_dofs, k)."""
        U = np.asarray(U, float).reshape(self.n_dofs, -1)
        k = U.shape[1]
        m = self.n_elements
        out = np.empty((k, m, 4, 6))
        # du_i/dx_j at the vertices, all columns at once: (e, q j, a) @ (e, a, i k), in element chunks
        Gt = self._grad_vertices.transpose(0, 1, 3, 2).reshape(m, 12, 10)  # (e, q j, a)
        Uk = U.reshape(self.n_nodes, 3 * k)
        step = max(1, 2_000_000 // (36 * k))
        for lo in range(0, m, step):
            hi = min(m, lo + step)
            g = np.matmul(Gt[lo:hi], Uk[self.element_dofs[lo:hi]]).reshape(hi - lo, 4, 3, 3, k)  # (e, q, j, i, c)
            tr = g[:, :, 0, 0] + g[:, :, 1, 1] + g[:, :, 2, 2]  # (e, q, c)
            o = out[:, lo:hi]  # (c, e, q, 6)
            for v, (i, j) in enumerate(((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))):
                if i == j:
                    o[..., v] = np.moveaxis(2 * self.mu * g[:, :, i, i] + self.lam * tr, -1, 0)
                else:
                    o[..., v] = np.moveaxis(self.mu * (g[:, :, i, j] + g[:, :, j, i]), -1, 0)
        return out

    def _singular_elements(self) -> np.ndarray:
        """Elements with a vertex within `singular_radius_m` of a singular surface edge, or within a fixed
        region's own `exclusion_m` of its surface."""
        seg, sharp = self._singular_segments()
        # the zones of the part's own corners and of the other singular edges, each segment sampled once
        self.edge_zone = self._near_segments(seg[sharp], self.singular_radius_m)
        out = self.edge_zone | self._near_segments(seg[~sharp], self.singular_radius_m)
        for r in self.fixed:
            if r.exclusion_m is not None and r.exclusion_m > self.singular_radius_m:
                t = self.boundary_tris[self.region_facets[r.name]]
                out |= self._near_segments(_triangle_edges(t), r.exclusion_m)
        return out

    def _singular_segments(self) -> tuple[np.ndarray, np.ndarray]:
        """(k, 2) vertex pairs of the singular surface edges: rims of regions, sharp free concave edges, every
        edge of a fixed surface; and (k,) which of them are sharp free concave edges (the part's own corners)."""
        tri = self.boundary_tris
        surf = trimesh.Trimesh(self.nodes_m, tri, process=False)
        adj = surf.face_adjacency
        edges = surf.face_adjacency_edges
        sharp = (~surf.face_adjacency_convex) & (surf.face_adjacency_angles > math.radians(SHARP_EDGE_DEG))
        regions = self.fixed + self.loaded
        in_region = np.zeros((len(tri), len(regions)), bool)
        for i, r in enumerate(regions):
            in_region[self.region_facets[r.name], i] = True
        rim = np.any(in_region[adj[:, 0]] != in_region[adj[:, 1]], axis=1)
        free = ~in_region[adj[:, 0]].any(axis=1) & ~in_region[adj[:, 1]].any(axis=1)
        keep = (sharp & free) | rim
        seg, corner = edges[keep], (sharp & free)[keep]
        if self.fixed:  # every edge of a fixed surface
            fixed_tris = tri[np.concatenate([self.region_facets[r.name] for r in self.fixed])]
            seg = np.vstack([seg, _triangle_edges(fixed_tris)])
            corner = np.r_[corner, np.zeros(len(seg) - len(corner), bool)]
        return seg, corner

    def _near_segments(self, seg: np.ndarray, radius_m: float) -> np.ndarray:
        """Elements with a vertex within `radius_m` of one of the segments (vertex pairs)."""
        if len(seg) == 0 or radius_m <= 0:
            return np.zeros(self.n_elements, bool)
        a, b = self.nodes_m[seg[:, 0]], self.nodes_m[seg[:, 1]]
        step = radius_m / 4
        n = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / step).astype(int))
        t = np.concatenate([np.linspace(0, 1, k + 1) for k in n])
        ia = np.repeat(np.arange(len(seg)), n + 1)
        samples = a[ia] + t[:, None] * (b - a)[ia]
        d, _ = cKDTree(samples).query(self.nodes_m, distance_upper_bound=2 * radius_m)
        near_node = d < radius_m - step / 2
        return near_node[self.tets].any(axis=1)

    # --- results -----------------------------------------------------------------------------
    def unit_stresses(self) -> UnitStresses:
        names = tuple(r.name for r in self.loaded)
        cen = np.array([self.region_props[n]["centroid_m"] for n in names]).reshape(-1, 3)
        return UnitStresses(self.nodes_m, self.tets, names, cen, self.unit_stress_pa, self.excluded,
                            self.singular_radius_m, self.edge_zone)

    def displacement(self, coeffs: np.ndarray) -> np.ndarray:
        """(n_p2_nodes, 3) displacement [m] for unit weights `coeffs` (6 r,)."""
        return (self.unit_displacement @ np.asarray(coeffs, float)).reshape(self.n_nodes, 3)

    def displacement_at(self, points_m: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
        """(n, 3) displacement [m] interpolated at points inside the mesh."""
        P = self.basis.probes(np.asarray(points_m, float).T)
        return np.asarray(P @ self.displacement(coeffs))


_MKL_LOCATED: list[bool] = []


def _locate_mkl_rt() -> None:
    """Tell pypardiso where MKL's runtime library is, once per process (its documented PYPARDISO_MKL_RT).

    Without it, when `ctypes.util.find_library` does not see the pip-installed `mkl` (it does not look into a
    venv's lib/), every `PyPardisoSolver()` - one at pypardiso's import, one per factorisation - globs the
    whole of sys.prefix recursively for the library: 2-5 s each on this machine, more than the factorisation.
    The `mkl` distribution lists its files, so the path is found without a walk. An environment value that is
    already set is kept.
    """
    with _PROCESS_STATE:
        if _MKL_LOCATED:
            return
        _MKL_LOCATED.append(True)
        if os.environ.get("PYPARDISO_MKL_RT"):
            return
        from ctypes.util import find_library

        if find_library("mkl_rt"):
            return
        try:
            from importlib.metadata import PackageNotFoundError, files
        except ImportError:  # pragma: no cover
            return
        try:
            found = sorted((str(f.locate()) for f in files("mkl") or () if f.name.startswith("libmkl_rt.so")),
                           key=len)
        except PackageNotFoundError:
            return
        found = [f for f in found if os.path.isfile(f)]
        if found:
            os.environ["PYPARDISO_MKL_RT"] = os.path.realpath(found[0])


class SpdFactor:
    """Factorisation of a symmetric positive definite sparse matrix, reused per solve.

    MKL PARDISO (`pypardiso`, supernodal Cholesky with a nested-dissection ordering, about 4 times as fast
    as SuperLU on the bracket) when it is installed, in `precision` (a "single" factor solves to about 1e-2:
    `ElasticModel.solve_rhs` iterates on it), else SuperLU (minimum-degree ordering on A + A^T) in double
    precision. `name` and `precision` say which.
    """

    def __init__(self, A: sp.csr_matrix, solver: str = "auto", upper: bool = False, precision: str = "double",
                 node_dofs: int = 1):
        """`upper`: A holds only the upper triangle of the symmetric matrix (else both, and only the upper
        one is read by PARDISO). `node_dofs`: rows come in consecutive groups of this many (a node's DOFs,
        coupled as one block): PARDISO then orders the node graph, a ninth of the entries for 3 (0.6 + 0.7 s
        for the analysis on the bracket's level 0 instead of 1.8 s, 1 % less fill), and factorises with
        that ordering spread to the node's DOFs."""
        if solver not in SOLVERS:
            raise ParameterError(f"solver={solver!r} is not valid: one of {', '.join(SOLVERS)}")
        if precision not in PRECISIONS:
            raise ParameterError(f"precision={precision!r} is not valid: one of {', '.join(PRECISIONS)}")
        A = sp.csr_matrix(A, dtype=float)
        self.n = A.shape[0]
        self._pardiso = None
        self.precision = "double"
        try:
            if solver == "superlu":
                raise ImportError
            _locate_mkl_rt()
            import pypardiso  # noqa: F401  optional: `pip install pypardiso`
        except ImportError:
            if solver == "pardiso":
                raise ParameterError("solver='pardiso' needs the pypardiso package (pip install pypardiso)") from None
            self.name = "SuperLU"
            if upper:
                A = _symmetric_from_upper(A)
            try:
                self._lu = splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
            except RuntimeError as err:  # "Factor is exactly singular"
                raise GeometryError(f"FEA stiffness is singular ({err}); is the fixed region holding the part?") from None
            return
        import weakref

        from pypardiso.pardiso_wrapper import PyPardisoError

        self.name = "PARDISO"
        solver = _pardiso_solver()
        self._upper = A if upper else sp.triu(A, format="csr")
        self._upper.sort_indices()
        if precision == "single":
            # iparm(28) = 1: MKL reads the matrix and right-hand sides as float32 and factorises in float32;
            # pypardiso's own checks insist on float64, so the factor calls its ctypes wrapper directly
            solver.set_iparm(28, 1)
            self._upper = self._upper.astype(np.float32)
            self.precision = "single"
        try:
            if node_dofs > 1 and self.n % node_dofs == 0 and self.n > 0:
                solver.set_iparm(5, 1)  # the permutation in `perm` is the user's
                solver.perm = _node_ordering(self._upper, node_dofs)
            if self.precision == "single":
                solver.set_phase(12)  # analysis and numerical factorisation
                solver._call_pardiso(self._upper, np.zeros((self.n, 1), np.float32))
            else:
                solver.factorize(self._upper)
        except PyPardisoError as err:
            solver.free_memory(everything=True)
            raise GeometryError(f"FEA stiffness is not positive definite (PARDISO: {err}); is the fixed region "
                                "holding the part?") from None
        self._pardiso = solver
        # MKL keeps the factor and the analysis outside Python's heap: phase -1 (everything) frees both, phase 0
        # the factor only, which leaked ~0.3 GB a screening trial (a search worker reached 12 GB and was OOM-killed)
        weakref.finalize(self, solver.free_memory, True)

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.ascontiguousarray(b, float)
        if self._pardiso is None:
            return self._lu.solve(b)
        if self.precision == "single":
            self._pardiso.set_phase(33)
            bf = np.asfortranarray(b.reshape(self.n, -1), np.float32)
            return self._pardiso._call_pardiso(self._upper, bf).astype(float).reshape(b.shape)
        return self._pardiso.solve(self._upper, b).reshape(b.shape)


def _pardiso_solver():
    """A pypardiso solver for a real SPD matrix (upper triangle in CSR) with PARDISO_IPARM set."""
    from pypardiso import PyPardisoSolver

    solver = PyPardisoSolver(mtype=2)
    for i, v in PARDISO_IPARM.items():  # 1-based, as pypardiso and MKL's documentation number them
        solver.set_iparm(i, v)
    return solver


def _node_ordering(upper: sp.csr_matrix, k: int) -> np.ndarray:
    """PARDISO's nested-dissection ordering of the node graph (every k-th row and column of the upper
    triangle: a node's block is dense) spread to the k DOFs of each node: a 1-based int32 permutation."""
    N = sp.csr_matrix(upper[0::k, 0::k], dtype=float)
    N.sort_indices()
    o = _pardiso_solver()
    o.set_iparm(5, 2)  # return the ordering it computes in `perm`
    o.perm = np.zeros(N.shape[0], np.int32)
    o.set_phase(11)  # analysis only
    try:
        o._call_pardiso(N, np.zeros((N.shape[0], 1)))
    finally:
        o.free_memory(everything=True)
    return (k * (o.perm[:, None].astype(np.int64) - 1) + np.arange(k) + 1).ravel().astype(np.int32)


@functools.cache
def _p2_reference_tables() -> tuple[np.ndarray, np.ndarray]:
    """Constants of scikit-fem's P2 tetrahedron on the reference element (X in the unit tetrahedron):
    R (55, 3, 3), R[p, k, l] = int dphi_a/dX_k dphi_b/dX_l dX for the node pairs p = (a, b) of
    ``np.triu_indices(10)`` (the gradients are linear: the degree-2 rule is exact), and Dv (4, 10, 3), the
    gradients at the four reference vertices (0,0,0), (1,0,0), (0,1,0), (0,0,1)."""
    from skfem import ElementTetP2
    from skfem.quadrature import get_quadrature

    e = ElementTetP2()
    X, w = get_quadrature(e.refdom, 2)
    Xv = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    dq = np.stack([e.lbasis(X, i)[1] for i in range(10)])   # (10, 3, q)
    dv = np.stack([e.lbasis(Xv, i)[1] for i in range(10)])  # (10, 3, 4)
    pa, pb = np.triu_indices(10)
    R = np.einsum("akq,blq,q->abkl", dq, dq, w)[pa, pb]
    Dv = np.ascontiguousarray(dv.transpose(2, 0, 1))
    R.flags.writeable = Dv.flags.writeable = False  # shared by every model of the process
    return R, Dv


def _affine_inverse(nodes: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per tetrahedron, the inverse Jacobian Jinv[e, k, i] = dX_k/dx_i of the affine map from the reference
    element (x = p0 + J X, the columns of J the edges p_k - p0) and |det J| (six times the volume)."""
    p = nodes[tets]
    J = (p[:, 1:] - p[:, :1]).transpose(0, 2, 1)  # (m, 3, 3): J[e, i, k] = (p_k - p_0)_i
    try:
        inv = np.linalg.inv(J)
    except np.linalg.LinAlgError:  # one J exactly singular: a flat tetrahedron
        raise GeometryError("FEA mesh has a flat (zero-volume) tetrahedron") from None
    return inv, np.abs(np.linalg.det(J))


def _triangle_edges(tris: np.ndarray) -> np.ndarray:
    """(3 n, 2) vertex pairs of the three edges of each of the (n, 3) triangles (shared edges repeated)."""
    return np.vstack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])


def _symmetric_from_upper(U: sp.csr_matrix) -> sp.csr_matrix:
    """The symmetric matrix whose upper triangle (diagonal included) is U."""
    return (U + sp.triu(U, k=1, format="csr").T).tocsr()


def _symmetric_product(U: sp.csr_matrix, x: np.ndarray) -> np.ndarray:
    """A x for the symmetric A whose upper triangle is U: U x + U^T x - diag(U) x."""
    d = U.diagonal()
    return U @ x + U.T @ x - (d[:, None] * x if x.ndim == 2 else d * x)


def _block_csr_upper(element_nodes: np.ndarray, pair_blocks: np.ndarray, n_nodes: int) -> sp.csr_matrix:
    """Upper triangle (diagonal included) of the symmetric global matrix (3 n, 3 n) of element 3 x 3 node
    blocks, duplicates summed (half the pairs of the full matrix to sort and sum).

    Each element's pairs a <= b are placed at (min, max) of their global nodes, so a pair whose global nodes
    are swapped must come with the transposed block (in a symmetric element matrix block (b, a) is block
    (a, b) transposed; `ElasticModel._assemble` builds them so); the node-diagonal blocks are whole and their
    lower part is cut at the end.

    Args:
        element_nodes: (m, k) node numbers of each element.
        pair_blocks: (m, P, 3, 3) the block of each element pair, coupling node min(a, b) to node max(a, b) by
            global number, for the P = k (k + 1) / 2 pairs of ``np.triu_indices(k)`` in that order.
        n_nodes: node count; DOF 3 p + i is component i of node p.
    """
    m, k = element_nodes.shape
    a, b = np.triu_indices(k)
    na, nb = element_nodes[:, a], element_nodes[:, b]  # (m, P)
    key = (np.minimum(na, nb).astype(np.int64) * n_nodes + np.maximum(na, nb)).ravel()
    order = np.argsort(key)
    key = key[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    picked = pair_blocks.reshape(m * len(a), 9)[order]
    summed = np.add.reduceat(picked, starts, axis=0)
    pairs = key[starts]
    indptr = np.r_[0, np.cumsum(np.bincount(pairs // n_nodes, minlength=n_nodes))]
    full = sp.bsr_matrix((summed.reshape(-1, 3, 3), pairs % n_nodes, indptr), shape=(3 * n_nodes, 3 * n_nodes))
    full = full.tocsr()
    # cut the lower parts of the node-diagonal blocks (a mask: sp.triu goes through COO, 3x as long)
    rows = np.repeat(np.arange(3 * n_nodes), np.diff(full.indptr))
    keep = full.indices >= rows
    indptr = np.r_[0, np.cumsum(np.bincount(rows[keep], minlength=3 * n_nodes))]
    return sp.csr_matrix((full.data[keep], full.indices[keep], indptr), shape=full.shape)


# ------------------------------------------------------------------------------------------- convergence
#: largest relative change of a governing peak between two levels that counts as settled (`converge`'s tol)
CONVERGENCE_TOL = 0.05
#: why `converge` stopped refining (Converged.stopped), and what each means to a reader
STOP_REASONS = {"converged": "converged", "levels": "the level limit", "time": "the time budget",
                "elements": "the element cap"}


@dataclass(frozen=True)
class ConvergenceLevel:
    elements: int
    dofs: int
    peaks_pa: tuple[float, ...]   # per case, away from singular edges
    change: float                 # max relative change of the governing peaks vs the previous level
    seconds: float
    #: wall time [s] of each phase: mesh (tetgen or refinement, and the model's mesh set-up), assemble,
    #: factorise, solve (unit loads), stress (unit stresses, singular zones), evaluate (the cases' peaks)
    timings: dict = field(default_factory=dict)
    #: elements solved at this level: all of them, fewer on a submodel level (`converge`'s submodel_buffer_m),
    #: 0 on a level taken from unit stresses solved before
    solved_elements: int | None = None


@dataclass
class Converged:
    """Result of `converge`: the finest model, its unit stresses and the refinement history."""

    model: ElasticModel | None  # None when the finest level is `converge`'s `start` (solved before)
    unit: UnitStresses
    levels: list[ConvergenceLevel] = field(default_factory=list)
    converged: bool = False
    #: why refinement stopped: one of STOP_REASONS ("converged", "levels": max_levels reached, "time": the
    #: time budget, "elements": the next level would have exceeded max_elements)
    stopped: str = "converged"
    #: the unit stresses of the levels before the finest, newest first, as many as the verdict compared
    #: (`settle_levels`): what `settled_on` judges a new load case by, without solving again
    previous: list[UnitStresses] = field(default_factory=list)

    @property
    def elements(self) -> int:
        return self.unit.n_elements


def converge(build: Callable[[], tuple[np.ndarray, np.ndarray]], youngs_modulus_pa: float, poisson_ratio: float,
             fixed: Sequence[Region], loaded: Sequence[Region], cases: Sequence[Mapping[str, RegionLoad]],
             tol: float = CONVERGENCE_TOL, max_levels: int = 4, near_peak: float = 0.97, zone_sizes: float = 0.75,
             max_zones: int = 32, governing_fraction: float = 0.5,
             bisections: int = 3, singular_radius_m: float = SINGULAR_RADIUS_M, time_budget_s: float | None = None,
             progress: Callable[[str], None] | None = None, surfaces: Sequence[Cylinder] = (),
             solver: str = "auto", governing_stress_pa: float | None = None, settle_levels: int = 2,
             on_level: Callable[[ElasticModel, UnitStresses], None] | None = None,
             max_elements: int | None = None, start: UnitStresses | None = None,
             submodel_buffer_m: float | None = None) -> Converged:
    """Refine the mesh around the stress peaks until they settle.

    Level 0 is the mesh `build()` returns. Each further level runs `bisections` rounds of conforming
    longest-edge bisection (three rounds halve the edge length) on the elements within `zone_sizes`
    local element sizes of a peak: the peak of every governing case and every element whose stress is
    within `near_peak` of it (so a competing hot spot is refined too), at most `max_zones` of them. Singular zones are never refined
    on purpose. Governing cases are those whose peak reaches `governing_stress_pa` (the load check passes
    strength / (2 x required safety factor): every case whose safety factor is below twice the required one);
    without it, those whose peak is at least `governing_fraction` of the largest. Converged when the largest
    relative change of a governing peak between two levels (judged on the cases governing at either level,
    so a case that drops below the line is still watched) is below `tol` on `settle_levels` successive
    refinements, or when no case governs (every safety factor is at least twice the required one at level 0:
    the verdict stands on that mesh). One change below `tol` is not enough: at a singular edge the peak
    grows with every level, and one level can grow by less than `tol` by chance (a bracket design changed
    4.7 % at level 1, then its 0.1 mm neighbours 11-19 % at every level to level 4).

    Args:
        build: returns (nodes, tets) of the level-0 mesh.
        cases: load cases (region name -> RegionLoad), used to judge convergence.
        surfaces: the true curved faces of the part (see `Cylinder`): boundary nodes that refinement adds
            on their facets are moved onto them, so the peaks converge to the part's, not the polygon's.
        time_budget_s: stop refining (unconverged) when the next level would likely exceed it [s].
        settle_levels: successive refinements whose change must be below `tol` (>= 1).
        on_level: called with each level's model and unit stresses (diagnostics, tests); not for a `start` level.
        start: unit stresses already solved (with these supports and regions) on the level-0 mesh, e.g. a mesh
            refined for other cases: level 0 is evaluated on them instead of solved again (`build` is not called;
            the level's model is None), and refinement goes on from their mesh.
        max_elements: stop refining (unconverged, ``stopped="elements"``) rather than solve a level with more
            elements than this; memory grows with the elements (the factor and the unit stresses of every
            region). A level-0 mesh above it is not solved: GeometryError (features far finer than the mesh
            size, e.g. a 0.1 mm fillet, make tetgen's mesh that large; two such solves side by side were
            OOM-killed on 24 GB).
        submodel_buffer_m: solve a refined level only on the elements within this distance [m] of the ones
            this level's refinement changed, every other node keeping the previous level's displacement (a
            displacement-driven submodel, `Prescribed`; None: solve every level whole). The elements outside
            are the previous level's, so the only approximation is that the change of stiffness inside does
            not move the nodes `submodel_buffer_m` away from it; the level-0 solve is always whole.

    Returns:
        Converged with the finest model, history and flag.
    """
    from dataclasses import replace

    if settle_levels < 1:
        raise ValueError(f"settle_levels must be >= 1, got {settle_levels}")
    t_start = time.perf_counter()
    if start is None:
        nodes, tets = build()
        t_mesh = time.perf_counter() - t_start
        if max_elements is not None and len(tets) > max_elements:
            raise GeometryError(f"the level-0 mesh has {len(tets)} elements, above the element cap of {max_elements} "
                                "(--max-elements; memory grows with the elements): the part has features far finer "
                                "than the mesh size, such as a fillet of a fraction of a millimetre")
        nodes = _snap_boundary_nodes(np.asarray(nodes, float), np.asarray(tets), 0, surfaces)  # tetgen's Steiner points
    else:
        nodes, tets, t_mesh = start.nodes_m, start.tets, 0.0
    levels: list[ConvergenceLevel] = []
    prev = prev_gov = None
    model = unit = None
    previous: list[UnitStresses] = []  # the levels before this one, newest first (at most settle_levels)

    def done(converged: bool, stopped: str = "converged") -> Converged:
        return Converged(model, unit, levels, converged, stopped, previous[:settle_levels])

    for level in range(max_levels + 1):
        if unit is not None:
            previous.insert(0, unit)
            del previous[settle_levels:]
        t0 = time.perf_counter()
        if level == 0 and start is not None:
            model, unit, solved = None, start, dict.fromkeys(("mesh", "assemble", "factorise", "solve", "stress"), 0.0)
            n_dofs = 3 * (len(start.nodes_m) + len(_edges(start.tets)))  # P2: a node per vertex and per edge
            n_solved = 0
            t_eval = time.perf_counter()
        else:
            prescribed = None
            if submodel_buffer_m is not None and model is not None:  # the previous level's model, solved here
                sub = _submodel_elements(nodes, tets, len(model.nodes_m), submodel_buffer_m)
                if sub is not None:
                    prescribed = Prescribed(sub, model.basis.doflocs.T, model.unit_displacement)
            model = ElasticModel(nodes, tets, youngs_modulus_pa, poisson_ratio, fixed, loaded, singular_radius_m,
                                 solver, prescribed=prescribed)
            solved, n_dofs = model.timings, model.n_dofs
            n_solved = len(tets) if prescribed is None else int(np.count_nonzero(prescribed.elements))
            t_eval = time.perf_counter()
            unit = model.unit_stresses()
        C = np.array([unit.coefficients(c) for c in cases]).reshape(len(cases), -1)
        vm = unit.von_mises_many(C) if len(C) else np.zeros((0, unit.n_elements))  # (cases, m)
        kept = np.where(unit.excluded[None, :], -1.0, vm)
        peaks = kept.max(axis=1) if len(C) else np.zeros(0)
        top = float(peaks.max()) if peaks.size else 0.0
        if top <= 0:
            gov = np.zeros(len(peaks), bool)
        elif governing_stress_pa is not None:
            gov = peaks >= governing_stress_pa
        else:
            gov = peaks >= governing_fraction * top
        judged = gov | prev_gov if prev is not None else gov
        change = (float(np.max(np.abs(peaks[judged] - prev[judged]) / peaks[judged]))
                  if prev is not None and judged.any() else math.inf)
        dt = time.perf_counter() - t0
        timings = dict(solved, evaluate=time.perf_counter() - t_eval)
        timings["mesh"] += t_mesh
        if on_level is not None and model is not None:
            on_level(model, unit)
        levels.append(ConvergenceLevel(unit.n_elements, n_dofs, tuple(map(float, peaks)), change, dt + t_mesh,
                                       timings, n_solved))
        if progress:
            local = f" ({n_solved} solved)" if 0 < n_solved < unit.n_elements else ""
            progress(f"level {level}: {unit.n_elements} elements{local}, {n_dofs} DOF, "
                     f"peak {top / 1e6:.3g} MPa, change {change:.1%}, {dt:.1f} s{' (solved before)' if model is None else ''}")
        settled = len(levels) > settle_levels and all(lv.change < tol for lv in levels[-settle_levels:])
        if top == 0.0 or settled or not judged.any():  # (or no case near the required safety factor): done
            return done(True)
        if level == max_levels:
            return done(False, "levels")
        if time_budget_s is not None and time.perf_counter() - t_start + 2.0 * dt > time_budget_s:
            return done(False, "time")
        if max_elements is not None and unit.n_elements >= max_elements:
            if progress:
                progress(f"not refined further: {unit.n_elements} elements, at or above the cap of {max_elements}")
            return done(False, "elements")
        score = np.max(np.where(gov[:, None], kept / np.maximum(peaks, DIVIDE_GUARD)[:, None], -1.0), axis=0)
        hot = np.flatnonzero(score >= near_peak)
        hot = hot[np.argsort(-score[hot], kind="stable")[:max_zones]]
        centers = unit.nodes_m[unit.tets[hot]].mean(axis=1)
        radii = zone_sizes * np.cbrt(np.abs(_volumes(unit.nodes_m, unit.tets[hot])) * 6 * math.sqrt(2))
        t_refine = time.perf_counter()
        mesh = model.mesh if model is not None else _skfem_mesh(unit.nodes_m, unit.tets)
        with _PROCESS_STATE:
            skfem_log = logging.getLogger("skfem")
            old_level = skfem_log.level
            skfem_log.setLevel(logging.ERROR)  # skfem warns about array layout while refining
            try:
                for _ in range(bisections):
                    near = _near(mesh.p[:, mesh.t].mean(axis=1).T, centers, radii)
                    if not near.any():
                        break
                    n_before = mesh.p.shape[1]
                    mesh = mesh.refined(np.flatnonzero(near))
                    if surfaces:
                        snapped = _snap_boundary_nodes(mesh.p.T, mesh.t.T, n_before, surfaces)
                        mesh = replace(mesh, doflocs=np.ascontiguousarray(snapped.T))
            finally:
                skfem_log.setLevel(old_level)
        if max_elements is not None and mesh.t.shape[1] > max_elements:
            if progress:
                progress(f"not refined further: level {level + 1} would have {mesh.t.shape[1]} elements, above the "
                         f"cap of {max_elements}")
            return done(False, "elements")
        nodes, tets = mesh.p.T.copy(), mesh.t.T.astype(np.int64).copy()
        prev, prev_gov = peaks, gov
        t_mesh = time.perf_counter() - t_refine
    return done(False, "levels")


def settled_on(levels: Sequence[UnitStresses], cases: Sequence[Mapping[str, RegionLoad]],
               tol: float = CONVERGENCE_TOL) -> np.ndarray:
    """(k,) bool: which `cases` a refinement already settled, judged on its levels without solving again.

    `levels` are the unit stresses of one refinement, finest first (`Converged.unit`, then `Converged.previous`).
    A case is settled when its peak changed by less than `tol` between every two successive levels (the
    verdict `converge` gives a governing case, over as many levels) *and* the spot of its peak on each coarser
    level was refined in the next finer one (the finer element there has at most half the coarse one's
    volume), as `converge` refines round a governing case's peak: where the mesh did not change, neither does
    the peak, and that says nothing. So a mesh converged for some cases settles a new one whose peak lies where
    those were refined (a new log of a similar gait), and sends one that peaks elsewhere back to refinement.
    With fewer than two levels nothing is settled.
    """
    n = len(cases)
    if len(levels) < 2 or n == 0:
        return np.zeros(n, bool)
    C = [np.array([u.coefficients(c) for c in cases]) for u in levels]
    peaks = [u.peaks(c) for u, c in zip(levels, C)]
    vm = np.array([[p.von_mises_pa for p in ps] for ps in peaks])  # (levels, k)
    change = np.abs(vm[:-1] - vm[1:]) / np.maximum(vm[:-1], DIVIDE_GUARD)
    ok = np.all(change < tol, axis=0) & (vm[0] > 0)
    for j in range(1, len(levels)):  # each coarser level's peak spot was refined in the next finer level
        idx = np.flatnonzero(ok)
        if not len(idx):
            break
        coarse, finer = levels[j], levels[j - 1]
        x = np.array([coarse.nodes_m[coarse.tets[peaks[j][k].element]].mean(axis=0) for k in idx])
        v_coarse = np.abs(_volumes(coarse.nodes_m, coarse.tets[[peaks[j][k].element for k in idx]]))
        p = finer.nodes_m[finer.tets]
        tree = cKDTree(p.mean(axis=1))
        v_finer = np.abs(_volumes(finer.nodes_m, finer.tets[[_element_at(p, tree, xi) for xi in x]]))
        ok[idx] = v_coarse >= 2.0 * v_finer
    return ok


def _submodel_elements(nodes: np.ndarray, tets: np.ndarray, n_old: int, buffer_m: float) -> np.ndarray | None:
    """(m,) bool: the elements with a vertex within `buffer_m` of a vertex of an element that refinement changed
    (one with a vertex numbered `n_old` or above: bisection numbers the new vertices after the old ones, and
    every child has one); None when that is every element, or none changed (solve the level whole)."""
    changed = (np.asarray(tets) >= n_old).any(axis=1)
    if not changed.any():
        return None
    d, _ = cKDTree(nodes[np.unique(tets[changed])]).query(nodes, distance_upper_bound=buffer_m)
    near = np.isfinite(d)
    sub = near[tets].any(axis=1)
    return None if sub.all() else sub


def _element_at(p: np.ndarray, tree: cKDTree, x: np.ndarray, k: int = 16) -> int:
    """The element of the (m, 4, 3) vertex array `p` that holds the point x (the nearest centroid's when none of
    the k nearest, by `tree` of the centroids, does)."""
    _, near = tree.query(x, k=min(k, len(p)))
    near = np.atleast_1d(near)
    for e in near:
        T = (p[e, 1:] - p[e, 0]).T
        try:
            lam = np.linalg.solve(T, x - p[e, 0])
        except np.linalg.LinAlgError:
            continue
        if lam.min() >= -1e-9 and lam.sum() <= 1 + 1e-9:
            return int(e)
    return int(near[0])


def _snap_boundary_nodes(nodes: np.ndarray, tets: np.ndarray, first: int,
                         surfaces: Sequence["Cylinder | Torus"]) -> np.ndarray:
    """`nodes` with the boundary nodes numbered `first` or above moved onto `surfaces` (see `Cylinder`, `Torus`).

    Only nodes whose every surface triangle is a facet of that cylinder or normal to its axis move (so a
    flat face that crosses the cylinder's band keeps its nodes). A move that would invert or flatten an
    element (not expected: the moves are the polygon's sagitta) is skipped for that element's nodes.
    """
    if not surfaces or len(nodes) == first:
        return nodes
    faces = _tet_faces(tets)
    _, where, counts = np.unique(_face_keys(faces, len(nodes)), return_index=True, return_counts=True)
    tri = faces[where[counts == 1]]
    candidate = np.zeros(len(nodes), bool)
    candidate[tri.ravel()] = True
    candidate[:first] = False
    if not candidate.any():
        return nodes
    pt = nodes[tri]
    normal = np.cross(pt[:, 1] - pt[:, 0], pt[:, 2] - pt[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), DIVIDE_GUARD)[:, None]
    centroid = pt.mean(axis=1)
    q = nodes.copy()
    for cyl in surfaces:
        ok = np.ones(len(nodes), bool)
        np.logical_and.at(ok, tri.ravel(), np.repeat(cyl.facet_like(centroid, normal), 3))
        move = np.flatnonzero(candidate & ok)
        move = move[cyl.on_facets(q[move])]
        q[move] = cyl.project(q[move])
        candidate[move] = False
    before, after = _volumes(nodes, tets), _volumes(q, tets)
    bad = (np.sign(after) != np.sign(before)) | (np.abs(after) < 0.1 * np.abs(before))
    if bad.any():  # keep those nodes where they were
        keep = np.unique(tets[bad])
        q[keep] = nodes[keep]
    return q


def _tet_faces(tets: np.ndarray) -> np.ndarray:
    """(4 m, 3) the four faces of each tetrahedron, each as a sorted vertex triple (faces 0-3 of all elements in turn)."""
    t = np.asarray(tets)
    return np.sort(np.concatenate([t[:, [0, 1, 2]], t[:, [0, 1, 3]], t[:, [0, 2, 3]], t[:, [1, 2, 3]]]), axis=1)


def _face_keys(faces: np.ndarray, n_nodes: int) -> np.ndarray:
    """One integer per sorted vertex triple (equal exactly for equal triples): np.unique of these is several times
    as fast as np.unique(faces, axis=0), which compares rows as raw bytes after a structured view."""
    n = int(n_nodes)
    if n ** 3 >= 2 ** 63:  # (never at these meshes' sizes: 2 million nodes)
        return np.unique(faces, axis=0, return_inverse=True)[1].ravel()
    f = np.asarray(faces, np.int64)
    return (f[:, 0] * n + f[:, 1]) * n + f[:, 2]


def _edges(tets: np.ndarray) -> np.ndarray:
    """(e, 2) the distinct edges of `tets`, each as a sorted vertex pair."""
    e = np.sort(np.asarray(tets)[:, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]].reshape(-1, 2), axis=1)
    return np.unique(e, axis=0)


def _skfem_mesh(nodes_m: np.ndarray, tets: np.ndarray):
    """The scikit-fem MeshTet of (nodes, oriented tets), as an ElasticModel builds it."""
    from skfem import MeshTet

    return MeshTet(np.ascontiguousarray(np.asarray(nodes_m, float).T), np.ascontiguousarray(np.asarray(tets).T))


def _volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    p = nodes[tets]
    return np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6.0


def _near(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Points whose nearest centre is within that centre's radius."""
    if len(centers) == 0:
        return np.zeros(len(points), bool)
    d, i = cKDTree(centers).query(points)
    return d <= radii[i]
