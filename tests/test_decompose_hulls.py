"""Convex pieces: convexity, coverage, excess, CoACD in its child process, faults and the cache."""

from __future__ import annotations

import sys
import threading

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from kneedesign.decompose import cache, hulls
from kneedesign.decompose.hulls import HullOptions, convex_decomposition, exact_pieces, excess_volume_ratio
from kneedesign.decompose.standins import standin_bracket, standin_wheel
from kneedesign.errors import GeometryError


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("KNEEDESIGN_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def wheel():
    return standin_wheel()


@pytest.fixture(scope="module")
def bracket():
    return standin_bracket()


@pytest.fixture(scope="module")
def foundation_parts():
    from kneedesign.geometry.assembly import build_parts
    from kneedesign.params import load_design

    return build_parts(load_design("paper", None, {}))


def _small_ring() -> trimesh.Trimesh:
    """A coarse non-primitive ring for CoACD (no primitives given)."""
    return trimesh.creation.annulus(0.03, 0.05, 0.02, sections=16)


FAST_COACD = HullOptions(coacd_threshold=0.1, coacd_resolution=500, coacd_mcts_iterations=40,
                         coacd_preprocess="off", coacd_timeout_s=120)


def _assert_convex(hull: trimesh.Trimesh) -> None:
    """Every vertex of a convex mesh is on the hull and no vertex lies outside a face plane."""
    v = np.asarray(hull.vertices)
    assert len(ConvexHull(v).vertices) == len(v)
    normals = np.asarray(hull.face_normals)
    offsets = np.einsum("ij,ij->i", normals, hull.triangles[:, 0])
    assert (v @ normals.T - offsets[None, :]).max() <= 1e-9
    assert hull.volume > 0.0


def _part_samples(mesh: trimesh.Trimesh, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    surface, _ = trimesh.sample.sample_surface(mesh, n, seed=rng)
    box = rng.uniform(mesh.bounds[0], mesh.bounds[1], size=(4 * n, 3))
    inside = box[mesh.contains(box)]
    # ray-parity containment misfires on faces parallel to its ray (a hex bore); confirm by distance
    inside = inside[trimesh.proximity.signed_distance(mesh, inside) > 0]
    return np.vstack([surface, inside])


def _outside_all(points: np.ndarray, pieces, tol_m: float) -> np.ndarray:
    """Points farther than tol_m outside every piece (by face planes)."""
    worst = np.full(len(points), np.inf)
    for h in pieces:
        n = np.asarray(h.face_normals)
        d = np.einsum("ij,ij->i", n, h.triangles[:, 0])
        worst = np.minimum(worst, (points @ n.T - d[None, :]).max(axis=1))
    return points[worst > tol_m]


@pytest.mark.parametrize("which", ["wheel", "bracket"])
def test_exact_pieces_are_convex_cover_the_part_and_add_little(which, wheel, bracket):
    mesh, prims = {"wheel": wheel, "bracket": bracket}[which]
    result = convex_decomposition(mesh, which, prims)
    assert result.method == "exact"
    assert 1 <= len(result.hulls) <= 32
    for h in result.hulls:
        _assert_convex(h)
        assert len(h.vertices) <= 64
    assert len(_outside_all(_part_samples(mesh, 4000, 1), result.hulls, 1e-7)) == 0
    assert 0.0 <= result.excess_volume_ratio <= 0.05
    assert result.report()["meets_excess_target"]


@pytest.mark.parametrize("name", ["knee_bracket", "shin", "knee_wheel"])
def test_foundation_parts_get_exact_pieces(name, foundation_parts):
    part = foundation_parts[name]
    result = convex_decomposition(part.mesh, name, list(part.primitives))
    assert result.method == "exact"
    assert len(result.hulls) <= 32 and max(len(h.vertices) for h in result.hulls) <= 64
    assert len(_outside_all(_part_samples(part.mesh, 3000, 2), result.hulls, 1e-7)) == 0
    # reported excess is the manifold-boolean volume; check it against a Monte-Carlo estimate
    rng = np.random.default_rng(5)
    lo = np.min([h.bounds[0] for h in result.hulls], axis=0)
    hi = np.max([h.bounds[1] for h in result.hulls], axis=0)
    pts = rng.uniform(lo, hi, size=(50000, 3))
    n_in_union = len(pts) - len(_outside_all(pts, result.hulls, 0.0))
    n_in_part = int(part.mesh.contains(pts).sum())
    mc = (n_in_union - n_in_part) / n_in_part
    assert mc == pytest.approx(result.excess_volume_ratio, abs=0.02)
    if name != "knee_wheel":  # the default wheel's thin rim needs more than 32 sectors (see the report)
        assert result.excess_volume_ratio <= 0.05


def _ell(a: float = 0.04, b: float = 0.01, depth: float = 0.02) -> trimesh.Trimesh:
    """An L section (legs a long, b thick) extruded by depth along y: its hull adds the triangle between the legs."""
    legs = [trimesh.creation.box((a, depth, b)).apply_translation((a / 2, 0, b / 2)),
            trimesh.creation.box((b, depth, a)).apply_translation((b / 2, 0, a / 2))]
    return trimesh.boolean.union(legs, engine="manifold")


def test_a_concave_primitive_material_is_cut_at_its_own_face_planes():
    # one convex primitive (the L's bounding box) over a concave part: its material's hull fills the triangle
    # (a - b)^2 / 2 between the legs (the L's section is 2 a b - b^2: here 64 % excess); cut at an inner face
    # plane, the pieces are the legs' boxes and add nothing
    a, b, depth = 0.04, 0.01, 0.02
    ell = _ell(a, b, depth)
    bbox = trimesh.creation.box((a, depth, a)).apply_translation((a / 2, 0, a / 2))
    whole = convex_decomposition(ell, "ell", [bbox], HullOptions(excess_target=10.0), use_cache=False)
    assert len(whole.hulls) == 1  # meets its (loose) target: left as one piece
    assert whole.excess_volume_ratio == pytest.approx((a - b) ** 2 / 2 / (2 * a * b - b ** 2), rel=1e-6)
    cut = convex_decomposition(ell, "ell", [bbox], use_cache=False)
    assert cut.method == "exact" and len(cut.hulls) == 2
    assert cut.excess_volume_ratio <= 1e-9
    for h in cut.hulls:
        _assert_convex(h)
    assert len(_outside_all(_part_samples(ell, 2000, 4), cut.hulls, 1e-9)) == 0


def test_ring_sector_count_trades_hull_budget_for_excess(wheel):
    mesh, prims = wheel
    many = exact_pieces(mesh, prims, HullOptions(max_hulls=32))
    few = exact_pieces(mesh, prims, HullOptions(max_hulls=16))
    assert len(few) <= 16 < len(many)
    assert excess_volume_ratio(few, mesh) > excess_volume_ratio(many, mesh)


def test_coacd_path_on_a_mesh_without_primitives():
    ring = _small_ring()
    result = convex_decomposition(ring, "ring", None, FAST_COACD)
    assert result.method == "coacd" and not result.warnings
    assert 2 <= len(result.hulls) <= 32
    for h in result.hulls:
        _assert_convex(h)
        assert len(h.vertices) <= 64
    # CoACD approximates: points of the part lie inside some hull within 1 mm
    assert len(_outside_all(_part_samples(ring, 2000, 3), result.hulls, 1e-3)) == 0
    again = convex_decomposition(ring, "ring", None, FAST_COACD)  # from the cache, same order
    assert all(np.array_equal(a.vertices, b.vertices) for a, b in zip(result.hulls, again.hulls))


def test_coacd_crash_falls_back_to_one_hull_with_a_warning(monkeypatch):
    monkeypatch.setattr(hulls, "_worker_command", lambda src, dst: [sys.executable, "-c", "import os; os.abort()"])
    ring = _small_ring()
    with pytest.warns(RuntimeWarning, match="'crashy_ring'.*CoACD child exited"):
        result = convex_decomposition(ring, "crashy_ring", None, FAST_COACD)
    assert result.method == "convex_hull" and len(result.hulls) == 1
    assert "crashy_ring" in result.report()["warnings"][0]
    _assert_convex(result.hulls[0])


def test_coacd_timeout_falls_back_to_exact_pieces(monkeypatch, bracket):
    monkeypatch.setattr(hulls, "_worker_command", lambda src, dst: [sys.executable, "-c", "import time; time.sleep(60)"])
    mesh, prims = bracket
    options = HullOptions(method="coacd", coacd_timeout_s=1.0)
    with pytest.warns(RuntimeWarning, match="timed out.*exact pieces"):
        result = convex_decomposition(mesh, "bracket", prims, options)
    assert result.method == "exact" and len(result.hulls) == len(prims)


def test_non_watertight_mesh_is_a_geometry_error():
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2], process=False)
    with pytest.raises(GeometryError, match="'lid'.*not watertight"):
        convex_decomposition(open_box, "lid")


def test_degenerate_mesh_is_a_geometry_error():
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2], [0, 2, 1], [1, 2, 3]],
                           process=False)
    with pytest.raises(GeometryError, match="'flat'"):
        convex_decomposition(flat, "flat")


def test_concurrent_cache_writers_never_corrupt_an_entry():
    key = cache.cache_key("test", "digest", {"a": 1})
    arrays = {"v0": np.arange(3000.0).reshape(-1, 3)}
    errors = []

    def writer():
        try:
            for _ in range(20):
                cache.store(key, arrays, {"method": "exact"})
                hit = cache.load(key)
                assert hit is not None and np.array_equal(hit[0]["v0"], arrays["v0"])
        except Exception as exc:  # noqa: BLE001 - any error of a writer thread fails the test below (a SystemError
            errors.append(exc)  # once went unseen as a thread warning: see the next test)

    threads = [threading.Thread(target=writer) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert not [p for p in cache.cache_dir().iterdir() if p.suffix == ".tmp"]


def test_npz_reads_are_one_thread_at_a_time(tmp_path):
    """CPython 3.11's AST constructor keeps its recursion depth interpreter-wide (gh-106905) and numpy parses each
    .npy header with ast.literal_eval: a writer thread of the test above once raised a spurious "SystemError: AST
    constructor recursion depth mismatch" in cache.load. Every cache reader opens .npz files through
    fsutil.open_npz, which lets one thread of the process read at a time: four threads never overlap."""
    import time

    from kneedesign.fsutil import open_npz

    path = tmp_path / "a.npz"
    np.savez(path, x=np.arange(5.0))
    inside, peak, guard = [0], [0], threading.Lock()

    def reader():
        with open_npz(path) as z:
            with guard:
                inside[0] += 1
                peak[0] = max(peak[0], inside[0])
            time.sleep(0.05)
            assert np.array_equal(z["x"], np.arange(5.0))
            with guard:
                inside[0] -= 1

    threads = [threading.Thread(target=reader) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert peak[0] == 1


def test_a_corrupt_cache_entry_is_a_miss(bracket):
    mesh, prims = bracket
    first = convex_decomposition(mesh, "bracket", prims)
    entries = list(cache.cache_dir().glob("*.npz"))
    assert len(entries) == 1
    entries[0].write_bytes(b"not a zip file")
    again = convex_decomposition(mesh, "bracket", prims)
    assert [len(h.vertices) for h in again.hulls] == [len(h.vertices) for h in first.hulls]
