"""Finite-element validation against beam and bar theory, load distribution and linearity."""

import os
import signal
import sys
import time

import numpy as np
import pytest
import trimesh

from kneedesign.errors import GeometryError, ParameterError
from kneedesign.loads import fea
from kneedesign.loads.fea import (RESIDUAL_RTOL, STRESS_RTOL, ElasticModel, Region, RegionLoad, converge, tet_mesh,
                                  von_mises)

L, B, H = 0.1, 0.01, 0.01           # cantilever 100 x 10 x 10 mm along x, root at x = 0
E, NU = 1.65e9, 0.4                 # PA12
I = B * H ** 3 / 12
ROOT = Region.slab("root", (0, 0, 0), (1, 0, 0), 1e-7)
TIP = Region.slab("tip", (L, 0, 0), (1, 0, 0), 1e-7)


def _bar(length=L):
    box = trimesh.creation.box(extents=(length, B, H))
    box.apply_translation((length / 2, 0, 0))
    return box


@pytest.fixture(scope="module")
def cantilever():
    nodes, tets = tet_mesh(_bar(), max_edge_m=0.004)
    model = ElasticModel(nodes, tets, E, NU, [ROOT], [TIP])
    return model, model.unit_stresses()


def _top_fiber(model, stress, x_lo, x_hi):
    """sigma_xx at element vertices on the top face z = +H/2 with x in [x_lo, x_hi]."""
    X = model.nodes_m[model.tets]  # (m, 4, 3)
    sel = (np.abs(X[..., 2] - H / 2) < 1e-9) & (X[..., 0] >= x_lo) & (X[..., 0] <= x_hi)
    return X[..., 0][sel], stress[..., 0][sel]


def test_cantilever_tip_deflection_matches_euler_bernoulli(cantilever):
    model, unit = cantilever
    P = 10.0
    c = unit.coefficients({"tip": RegionLoad((0.0, 0.0, -P))})
    uz = model.displacement_at(np.array([[L, 0.0, 0.0]]), c)[0, 2]
    expected = -P * L ** 3 / (3 * E * I)
    assert uz == pytest.approx(expected, rel=0.05)


def test_cantilever_root_stress_matches_mc_over_i(cantilever):
    model, unit = cantilever
    P = 10.0
    c = unit.coefficients({"tip": RegionLoad((0.0, 0.0, -P))})
    x, sxx = _top_fiber(model, unit.stress(c), 0.2 * L, 0.8 * L)
    # beam theory: sigma_xx(top) = P (L - x) c / I; its value at the root is M c / I with M = P L
    slope, root = np.polyfit(x, sxx, 1)
    assert root == pytest.approx(P * L * (H / 2) / I, rel=0.05)
    assert slope == pytest.approx(-P * (H / 2) / I, rel=0.05)
    mid = np.abs(x - L / 2) < 0.004
    assert np.mean(sxx[mid]) == pytest.approx(P * (L / 2) * (H / 2) / I, rel=0.05)


def test_pure_moment_gives_uniform_bending_stress(cantilever):
    model, unit = cantilever
    M = 0.5  # N m about +y at the tip bends the top fibre into tension
    c = unit.coefficients({"tip": RegionLoad(moment_Nm=(0.0, M, 0.0))})
    _, sxx = _top_fiber(model, unit.stress(c), 0.2 * L, 0.8 * L)
    assert np.median(sxx) == pytest.approx(M * (H / 2) / I, rel=0.05)
    assert np.percentile(np.abs(sxx - M * (H / 2) / I), 90) < 0.05 * M * (H / 2) / I


def test_stiffness_is_skfems_linear_elasticity(cantilever):
    """The batched P2 assembly (upper triangle, node blocks) is the same matrix as scikit-fem's own
    `linear_elasticity` form on a vector P2 basis, to rounding."""
    from skfem import Basis, ElementTetP2, ElementVector, asm
    from skfem.models.elasticity import lame_parameters, linear_elasticity

    model, _ = cantilever
    vb = Basis(model.mesh, ElementVector(ElementTetP2()), intorder=2)
    ref = asm(linear_elasticity(*lame_parameters(E, NU)), vb)
    ours = np.zeros(model.n_dofs, int)  # our DOF 3 p + i is skfem's vector DOF of scalar node p, component i
    scalar, vector = np.asarray(model.basis.element_dofs), np.asarray(vb.element_dofs)
    for i in range(3):
        ours[3 * scalar.ravel() + i] = vector[i::3].ravel()
    free = ours[model.free]
    diff = model._Kff - ref[free][:, free]
    assert abs(diff).max() < 1e-12 * abs(ref).max()


def test_bar_in_tension_matches_f_over_a():
    length = 0.05
    nodes, tets = tet_mesh(_bar(length), max_edge_m=0.004)
    tip = Region.slab("tip", (length, 0, 0), (1, 0, 0), 1e-7)
    model = ElasticModel(nodes, tets, E, NU, [ROOT], [tip])
    unit = model.unit_stresses()
    F = 200.0
    c = unit.coefficients({"tip": RegionLoad((F, 0.0, 0.0))})
    s = unit.stress(c)
    X = model.nodes_m[model.tets]
    mid = (X[..., 0] > 0.3 * length) & (X[..., 0] < 0.7 * length)
    assert np.mean(s[..., 0][mid]) == pytest.approx(F / (B * H), rel=0.02)
    assert np.max(np.abs(s[..., 0][mid] - F / (B * H))) < 0.05 * F / (B * H)
    ux = model.displacement_at(np.array([[length, 0.0, 0.0]]), c)[0, 0]
    assert ux == pytest.approx(F * length / (E * B * H), rel=0.05)


def test_unit_loads_have_exact_resultants(cantilever):
    model, _ = cantilever
    F = model.unit_rhs().reshape(model.n_nodes, 3, 6)
    X = model.basis.doflocs.T
    c = model.region_props["tip"]["centroid_m"]
    for k in range(6):
        force = F[:, :, k].sum(axis=0)
        moment = np.cross(X - c, F[:, :, k]).sum(axis=0)
        e = np.eye(3)
        np.testing.assert_allclose(force, e[k] if k < 3 else 0.0, atol=1e-9)
        np.testing.assert_allclose(moment, e[k - 3] if k >= 3 else 0.0, atol=1e-9)


def test_moment_reference_point_is_honoured(cantilever):
    _, unit = cantilever
    # a force at a point off the centroid equals the force at the centroid plus its moment
    p = np.array([L, 0.003, 0.004])
    f = np.array([1.0, -2.0, 3.0])
    a = unit.coefficients({"tip": RegionLoad(tuple(f), point_m=tuple(p))})
    c = unit.region_centroids_m[0]
    b = unit.coefficients({"tip": RegionLoad(tuple(f), tuple(np.cross(p - c, f)))})
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_linearity_double_load_doubles_stress_and_zero_gives_zero(cantilever):
    model, unit = cantilever
    c = unit.coefficients({"tip": RegionLoad((3.0, -2.0, 5.0), (0.1, 0.2, -0.05))})
    vm1 = unit.von_mises_vertices(c)
    vm2 = unit.von_mises_vertices(2 * c)
    np.testing.assert_allclose(vm2, 2 * vm1, rtol=1e-12)
    assert unit.peak(2 * c).von_mises_pa == pytest.approx(2 * unit.peak(c).von_mises_pa, rel=1e-12)
    assert np.all(unit.von_mises_vertices(np.zeros_like(c)) == 0.0)
    # superposition agrees with a direct solve of the combined load vector within the solver's contract:
    # each solved field is within STRESS_RTOL of its own peak, so the difference is within
    # STRESS_RTOL (sum_k |c_k| peak_k + peak of the direct solve)
    U = model.solve_rhs(model.unit_rhs() @ c)
    unit_peaks = von_mises(unit.unit_stress_pa).max(axis=(1, 2))
    direct = model.stress_from_displacement(U)[0]
    bound = STRESS_RTOL * (np.abs(c) @ unit_peaks + von_mises(direct).max())
    assert np.abs(direct - unit.stress(c)).max() <= bound


@pytest.mark.parametrize("solver", ["superlu", "auto"])
def test_solve_meets_its_accuracy_contract(solver):
    """Residual <= RESIDUAL_RTOL, and the stress error it implies (the stress of the residual load) is
    within STRESS_RTOL of the peak stress, with either factorisation."""
    nodes, tets = tet_mesh(_bar(), max_edge_m=0.004)
    model = ElasticModel(nodes, tets, E, NU, [ROOT], [TIP], solver=solver)
    unit = model.unit_stresses()
    f = model.unit_rhs() @ unit.coefficients({"tip": RegionLoad((3.0, -2.0, 5.0), (0.1, 0.2, -0.05))})
    U = model.solve_rhs(f)[:, 0]
    r = np.zeros_like(f)
    r[model.free] = f[model.free] - model._Kff @ U[model.free]
    assert np.linalg.norm(r) <= RESIDUAL_RTOL * np.linalg.norm(f[model.free])
    err = model.stress_from_displacement(model.solve_rhs(r))[0]  # u solves f - r exactly: error = stress of r
    assert von_mises(err).max() <= STRESS_RTOL * von_mises(model.stress_from_displacement(U[:, None])[0]).max()


def test_a_single_precision_factor_solves_to_the_contract_and_falls_back_to_double(monkeypatch):
    """PARDISO factorises in float32 (half the factor's memory, 1.5-2x faster) and CG preconditioned by it
    reaches the same residual contract: the unit stresses agree with a double factor's within STRESS_RTOL of
    their peaks. A CG that cannot get there within MAX_PCG_STEPS (here: none allowed) has the stiffness
    factorised again in double precision, and the solve still meets the contract."""
    pytest.importorskip("pypardiso")
    import kneedesign.loads.fea as fea

    nodes, tets = tet_mesh(_bar(), max_edge_m=0.004)
    single = ElasticModel(nodes, tets, E, NU, [ROOT], [TIP], precision="single")
    double = ElasticModel(nodes, tets, E, NU, [ROOT], [TIP], precision="double")
    assert single.factor.precision == "single" and double.factor.precision == "double"
    assert single.pcg_steps >= 1 and single.last_residual.max() <= RESIDUAL_RTOL
    a, b = single.unit_stress_pa, double.unit_stress_pa
    peaks = von_mises(b).max(axis=(1, 2))
    assert np.all(np.abs(a - b).max(axis=(1, 2, 3)) <= STRESS_RTOL * peaks)
    monkeypatch.setattr(fea, "MAX_PCG_STEPS", 0)
    fallback = ElasticModel(nodes, tets, E, NU, [ROOT], [TIP], precision="single")
    assert fallback.factor.precision == "double" and fallback.last_residual.max() <= RESIDUAL_RTOL
    assert np.all(np.abs(fallback.unit_stress_pa - b).max(axis=(1, 2, 3)) <= STRESS_RTOL * peaks)
    with pytest.raises(ParameterError, match=r"precision='half' is not valid: one of single, double"):
        ElasticModel(nodes, tets, E, NU, [ROOT], [TIP], precision="half")


def test_thin_plate_solves_to_the_residual_contract():
    """A plain 200 x 50 x 10 mm PA12 plate (23.7 k P2 tets), clamped at one end and loaded at the other:
    the float32 LU used before stalled at a residual of 1e-3 and blamed the supports."""
    length, width, thick = 0.2, 0.05, 0.01
    box = trimesh.creation.box(extents=(length, width, thick))
    box.apply_translation((length / 2, 0, 0))
    nodes, tets = tet_mesh(box, max_edge_m=0.004)
    assert 20000 < len(tets) < 28000
    tip = Region.slab("tip", (length, 0, 0), (1, 0, 0), 1e-7)
    model = ElasticModel(nodes, tets, E, NU, [ROOT], [tip])
    assert model.last_residual.max() <= RESIDUAL_RTOL
    # and it is right: tip deflection of the cantilever plate (Euler-Bernoulli, plate width/thickness 5)
    c = model.unit_stresses().coefficients({"tip": RegionLoad((0.0, 0.0, -10.0))})
    uz = model.displacement_at(np.array([[length, 0.0, 0.0]]), c)[0, 2]
    assert uz == pytest.approx(-10.0 * length ** 3 / (3 * E * width * thick ** 3 / 12), rel=0.05)


def test_von_mises_of_known_states():
    s = np.array([[100.0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 50.0], [70.0, 70.0, 70.0, 0, 0, 0]])
    np.testing.assert_allclose(von_mises(s), [100.0, 50.0 * np.sqrt(3), 0.0], atol=1e-9)


def test_batched_von_mises_is_von_mises_of_the_summed_stress(cantilever):
    """The batch path (unit stresses projected on a rank-5 basis, then a norm) gives the von Mises stress of
    the superposed Voigt stress at every vertex, and its peaks are the element maxima's."""
    _, unit = cantilever
    c = np.random.default_rng(3).normal(size=(5, len(unit.unit_stress_pa)))
    direct = np.stack([von_mises(unit.stress(ck)) for ck in c])  # (5, m, 4)
    np.testing.assert_allclose(unit.von_mises_many(c), direct.max(axis=2), rtol=1e-10, atol=1e-12 * direct.max())
    keep = ~unit.excluded
    for k, pk in enumerate(unit.peaks(c, batch=2)):
        assert pk.von_mises_pa == pytest.approx(direct[k][keep].max(), rel=1e-10)
        assert pk.raw_von_mises_pa == pytest.approx(direct[k].max(), rel=1e-10)


def test_singular_zone_is_at_the_root_edges(cantilever):
    model, unit = cantilever
    X = model.nodes_m[model.tets]
    near_root = X[..., 0].min(axis=1) < model.singular_radius_m - 1e-9
    assert unit.excluded[near_root].mean() > 0.5
    mid = X[..., 0].min(axis=1) > 0.3 * L
    mid &= X[..., 0].max(axis=1) < 0.7 * L
    assert not unit.excluded[mid].any()


def test_convergence_loop_refines_until_the_peak_settles():
    res = converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP],
                   [{"tip": RegionLoad((0.0, 0.0, -10.0))}], tol=0.05, max_levels=3)
    assert res.converged
    counts = [lv.elements for lv in res.levels]
    assert counts == sorted(counts) and len(counts) >= 3
    # settled on two successive refinements, not one (a singular edge can grow < tol once by chance)
    assert res.levels[-1].change < 0.05 and res.levels[-2].change < 0.05
    # the settled peak is the beam's bending stress a little away from the clamped root
    peak = res.levels[-1].peaks_pa[0]
    assert 0.8 * 6e6 < peak < 1.2 * 6e6


def test_refinement_stops_at_the_element_cap_and_says_so():
    """A level above max_elements is never solved: the finest solved level is kept, unconverged, with
    stopped == "elements" (a bracket check refined for a log's samples grew past 24 GB without a cap)."""
    case = [{"tip": RegionLoad((0.0, 0.0, -10.0))}]
    free = converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP], case, tol=0.05, max_levels=3)
    counts = [lv.elements for lv in free.levels]
    assert free.converged and free.stopped == "converged" and len(counts) >= 3
    said = []
    cap = (counts[0] + counts[1]) // 2  # level 1 would exceed it
    capped = converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP], case, tol=0.05,
                      max_levels=3, max_elements=cap, progress=said.append)
    assert not capped.converged and capped.stopped == "elements"
    assert [lv.elements for lv in capped.levels] == counts[:1] and capped.elements == counts[0] <= cap
    assert f"would have {counts[1]} elements, above the cap of {cap}" in said[-1]
    # a cap between levels 1 and 2 keeps level 1; one at the level-0 size keeps level 0 without refining
    mid = converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP], case, tol=0.05,
                   max_levels=3, max_elements=counts[1])
    assert (mid.stopped, [lv.elements for lv in mid.levels]) == ("elements", counts[:2])
    at = converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP], case, tol=0.05,
                  max_levels=3, max_elements=counts[0], progress=said.append)
    assert (at.stopped, len(at.levels)) == ("elements", 1) and "at or above the cap" in said[-1]
    # a level-0 mesh above the cap is not solved at all (it is the memory the cap guards)
    with pytest.raises(GeometryError, match=rf"level-0 mesh has {counts[0]} elements, above the element cap of "
                                            rf"{counts[0] - 1} \(--max-elements"):
        converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP], case, max_elements=counts[0] - 1)
    # the other stops are named too
    assert converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP], case, tol=0.0,
                    max_levels=1).stopped == "levels"
    assert converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP], case, tol=0.0,
                    max_levels=3, time_budget_s=1e-6).stopped == "time"


def test_a_start_level_is_evaluated_not_solved_again():
    """converge(start=unit) takes level 0 from unit stresses solved before (the load check's recorded pass starts
    from the corner cases' refined mesh) and refines on as if it had solved that mesh itself."""
    case = [{"tip": RegionLoad((0.0, 0.0, -10.0))}]
    solved = converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP], case, max_levels=0).unit

    def no_mesh():
        raise AssertionError("a start level must not be meshed")

    fresh = converge(lambda: (solved.nodes_m, solved.tets), E, NU, [ROOT], [TIP], case, tol=0.0, max_levels=1)
    reused = converge(no_mesh, E, NU, [ROOT], [TIP], case, tol=0.0, max_levels=1, start=solved)
    assert [lv.elements for lv in reused.levels] == [lv.elements for lv in fresh.levels]
    assert [lv.dofs for lv in reused.levels] == [lv.dofs for lv in fresh.levels]  # P2 nodes counted alike
    for a, b in zip(reused.levels, fresh.levels):
        assert a.peaks_pa == pytest.approx(b.peaks_pa, rel=1e-9)
    assert reused.levels[0].timings["factorise"] == 0.0 < fresh.levels[0].timings["factorise"]
    at_once = converge(no_mesh, E, NU, [ROOT], [TIP], case, max_levels=0, start=solved)
    assert at_once.unit is solved and at_once.model is None and at_once.elements == solved.n_elements


def test_one_small_change_is_not_convergence():
    """With settle_levels = 2 a run whose level-1 change is already below tol still refines once more;
    with settle_levels = 1 it stops there (the rule before FEA_VERSION 5)."""
    case = [{"tip": RegionLoad((0.0, 0.0, -10.0))}]
    one = converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP], case, tol=0.5,
                   max_levels=3, settle_levels=1)
    assert one.converged and len(one.levels) == 2 and one.levels[1].change < 0.5
    two = converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP], case, tol=0.5,
                   max_levels=3)
    assert two.converged and len(two.levels) == 3 and max(lv.change for lv in two.levels[1:]) < 0.5
    with pytest.raises(ValueError, match="settle_levels"):
        converge(lambda: tet_mesh(_bar(), max_edge_m=0.008), E, NU, [ROOT], [TIP], case, settle_levels=0)


def test_region_that_selects_nothing_is_an_error():
    nodes, tets = tet_mesh(_bar(), max_edge_m=0.01)
    with pytest.raises(GeometryError, match="selects no surface"):
        ElasticModel(nodes, tets, E, NU, [ROOT], [Region.ball("nowhere", (1.0, 1.0, 1.0), 0.001)])


def test_unheld_part_is_an_error():
    nodes, tets = tet_mesh(_bar(), max_edge_m=0.01)
    with pytest.raises(GeometryError, match="singular: no fixed region touches .*holding the part"):
        ElasticModel(nodes, tets, E, NU, [], [TIP])


def test_loose_second_body_is_found_before_factorising():
    """Two separate bars, only one clamped: singular, and the message says which piece is loose."""
    other = _bar()
    other.apply_translation((0.0, 0.05, 0.0))
    nodes, tets = tet_mesh(trimesh.util.concatenate([_bar(), other]), max_edge_m=0.01)
    root = Region.ball("root", (0.0, 0.0, 0.0), 0.009)  # the first bar's root face only
    with pytest.raises(GeometryError, match=r"no fixed region touches piece \d of 2"):
        ElasticModel(nodes, tets, E, NU, [root], [TIP])


_LINUX = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="tetgen runs watched in a forked child on Linux")


@_LINUX
def test_watched_tetgen_gives_the_same_mesh_as_tetgen_in_this_process():
    box = _bar()
    v, f = np.ascontiguousarray(box.vertices, float), np.ascontiguousarray(box.faces, np.int32)
    here = fea._tetgen_here(v, f, "pq2QFa1e-8", fea._tetgen_work, GeometryError)
    watched = fea._tetrahedralize(v, f, "pq2QFa1e-8")
    assert len(here[1]) > 100
    np.testing.assert_array_equal(watched[0], here[0])
    np.testing.assert_array_equal(watched[1], here[1])


@_LINUX
def test_a_stalled_tetgen_is_stopped_and_named():
    """A mesher that never returns (tetgen ran 10+ min on a 0.01 mm fillet) is killed at its time limit: a
    GeometryError naming it, within about that limit, and no child left behind."""
    def stall(*_):
        time.sleep(60)

    psutil = pytest.importorskip("psutil")
    before = {c.pid for c in psutil.Process().children()}
    box = _bar()
    t0 = time.monotonic()
    with pytest.raises(GeometryError, match=r"tetgen did not finish within 0.5 s on the FEA surface"):
        fea._tetrahedralize(box.vertices, box.faces.astype(np.int32), "pq2QF", timeout_s=0.5, work=stall)
    assert time.monotonic() - t0 < 10.0
    assert {c.pid for c in psutil.Process().children()} <= before  # killed and reaped: no child left behind


@_LINUX
def test_a_crashing_tetgen_is_contained_and_named():
    def crash(*_):
        os.kill(os.getpid(), signal.SIGSEGV)

    def fail(*_):
        raise RuntimeError("Failed to tetrahedralize")

    box = _bar()
    with pytest.raises(GeometryError, match=r"tetgen crashed on the FEA surface \(SIGSEGV\)"):
        fea._tetrahedralize(box.vertices, box.faces.astype(np.int32), "pq2QF", work=crash)
    with pytest.raises(GeometryError, match="tetgen failed on the FEA surface: Failed to tetrahedralize"):
        fea._tetrahedralize(box.vertices, box.faces.astype(np.int32), "pq2QF", work=fail)


HOLE_PLATE_LENGTH_M = 0.12


def _plate_with_a_hole():
    """Plate 120 x 50 x 5 mm along x from the root (x = 0), a central 10 mm hole (96-gon), pulled at its tip end:
    (surface, the tip region, the hole's Cylinder, Heywood's peak for 1 kN [Pa])."""
    import manifold3d as mf

    from kneedesign.geometry.mesh import cylinder, to_trimesh
    from kneedesign.loads.fea import Cylinder

    length, width, thick, d = HOLE_PLATE_LENGTH_M, 0.05, 0.005, 0.01
    plate = mf.Manifold.cube((length, width, thick)).translate((0.0, -width / 2, -thick / 2))
    plate -= cylinder((length / 2, 0.0, -thick), (0, 0, 1), 2 * thick, d / 2, 96)
    heywood = (2 + (1 - d / width) ** 3) * 1000.0 / ((width - d) * thick)
    return (to_trimesh(plate, "plate"), Region.slab("tip", (length, 0, 0), (1, 0, 0), 1e-7),
            Cylinder((length / 2, 0.0, 0.0), (0, 0, 1), d / 2, 96), heywood)


def test_refinement_converges_to_the_hole_not_to_its_facets():
    """Plate 120 x 50 x 5 mm, central 10 mm hole (96-gon), clamped at one end (nu = 0: the clamp is exact),
    pulled with 1 kN: Heywood's net-section Kt = 2 + (1 - d/W)^3 gives 2.512 x 5 MPa = 12.56 MPa. Without
    moving new boundary nodes onto the cylinder, refinement resolves the polygon's corners and the peak
    climbs past +10 % (12.8 -> 13.7 -> 14.3 MPa)."""
    surface, tip, hole, heywood = _plate_with_a_hole()
    length, d = HOLE_PLATE_LENGTH_M, 2 * hole.radius_m
    res = converge(lambda: tet_mesh(surface, 0.004), E, 0.0, [ROOT], [tip],
                   [{"tip": RegionLoad((1000.0, 0.0, 0.0))}], tol=0.05, max_levels=2, surfaces=[hole])
    assert res.converged
    assert res.levels[-1].peaks_pa[0] == pytest.approx(heywood, rel=0.05)
    # the refined hole wall is the cylinder: no boundary node is left inside the true radius (on a chord)
    p = res.model.nodes_m[np.unique(res.model.boundary_tris)]
    r = np.hypot(p[:, 0] - length / 2, p[:, 1])
    on_wall = r < d / 2 + 1e-6
    assert on_wall.sum() > 1000 and np.all(np.abs(r[on_wall] - d / 2) < 1e-12)


def test_a_submodel_with_the_whole_solution_on_its_kept_nodes_reproduces_the_whole_solve(cantilever):
    """The algebra of `Prescribed`: solving only the elements near the root, with every other node given the
    whole model's own displacement, gives back the whole model's displacement and stress (each solve meets the
    residual contract, so each stress is within STRESS_RTOL of its peak), and the kept nodes exactly."""
    from kneedesign.loads.fea import Prescribed

    whole, _ = cantilever
    near_root = whole.nodes_m[whole.tets].mean(axis=1)[:, 0] < 0.03
    sub = ElasticModel(whole.nodes_m, whole.tets, E, NU, [ROOT], [TIP],
                       prescribed=Prescribed(near_root, whole.basis.doflocs.T, whole.unit_displacement))
    assert 0 < len(sub.free) < len(whole.free) / 2
    kept = np.setdiff1d(np.arange(sub.n_dofs), sub.free)
    assert np.array_equal(sub.unit_displacement[kept], whole.unit_displacement[kept])
    s_sub, s_whole = sub.unit_stress_pa, whole.unit_stress_pa
    peak = np.abs(s_whole).max(axis=(1, 2, 3))
    assert np.all(np.abs(s_sub - s_whole).max(axis=(1, 2, 3)) <= 2 * STRESS_RTOL * peak)
    with pytest.raises(ValueError, match="not nodes of the previous model"):  # a kept node the old model lacks
        moved = whole.basis.doflocs.T + 1e-4
        ElasticModel(whole.nodes_m, whole.tets, E, NU, [ROOT], [TIP],
                     prescribed=Prescribed(near_root, moved, whole.unit_displacement))


def test_submodel_levels_match_whole_levels_at_the_hole():
    """Refinement levels solved as submodels (the elements within 8 mm of the refined ones; the rest keep the
    previous level's displacement) against the same levels solved whole, on the plate with the hole above: every
    level's peak within 0.5 % of the whole solve's (the kept nodes are the only approximation: measured 0.01-0.03 %
    at buffers of 2-8 mm; on the shipped bracket, where the last level's refinement differs, the converged peaks of
    the cases below SF 4 differ by up to 1.1 %), and still within 5 % of Heywood's Kt."""
    surface, tip, hole, heywood = _plate_with_a_hole()
    kw = dict(tol=0.0, max_levels=2, surfaces=[hole])
    runs = [converge(lambda: tet_mesh(surface, 0.004), E, 0.0, [ROOT], [tip], [{"tip": RegionLoad((1000.0, 0, 0))}],
                     submodel_buffer_m=buffer, **kw) for buffer in (None, 0.008)]
    whole, sub = ([lv.peaks_pa[0] for lv in r.levels] for r in runs)
    assert [lv.elements for lv in runs[0].levels] == [lv.elements for lv in runs[1].levels]
    assert all(0 < lv.solved_elements < lv.elements for lv in runs[1].levels[1:])  # the levels were submodels
    assert runs[1].levels[0].solved_elements == runs[1].levels[0].elements
    assert sub == pytest.approx(whole, rel=0.005)
    assert sub[-1] == pytest.approx(heywood, rel=0.05)


def _t_piece(fillet_radius_m: float, segments: int):
    """The bracket's flange disc with its arm (a flat strip down to z = -90 mm) and the bracket's own arm
    fillets, its curved faces, the clamp at the top of the disc, the load at the arm's end, the corner."""
    from kneedesign.geometry.bracket import Y_AXIS, arm_fillets, fillet_cylinders
    from kneedesign.geometry.mesh import box, cylinder, to_trimesh
    from kneedesign.loads.fea import Cylinder
    from kneedesign.params import load_design

    d = load_design("paper_first_print", overrides={"bracket_fillet_radius_m": fillet_radius_m, "mesh_segments": segments})
    r_f, t_f = d.bracket_flange_radius_m, d.bracket_flange_thickness_m
    r_c = d.shin_outer_diameter_m / 2 + d.bracket_wall_thickness_m
    body = cylinder((0, 0, 0), Y_AXIS, t_f, r_f, segments) + box((-r_c, 0, -0.09), (r_c, t_f, -0.3 * r_f))
    for wedge, cove in arm_fillets(d):
        body = body + (wedge - cove)
    corner = np.array([r_c, -np.sqrt(r_f ** 2 - r_c ** 2)])  # (x, z) of the sharp edge
    return to_trimesh(body, "t-piece"), [Cylinder(*c) for c in fillet_cylinders(d)], corner


@pytest.mark.parametrize("radius", [0.0, 0.004])
def test_fillet_lowers_the_reentrant_peak_and_it_stops_growing(radius):
    """Where the arm's side meets the flange rim the sharp edge is a re-entrant corner: its stress grows
    without bound under refinement (24 facets: 7.9 -> 10.2 -> 13.3 MPa). A 4 mm fillet holds it near 9 MPa, at
    the load check's faceting (`FEA_SEGMENTS`; at 24 facets its cove keeps 15 deg kinks that refinement resolves
    slowly: +2.5 %, +5.7 % over levels 1-2)."""
    from kneedesign.loads.check import FEA_SEGMENTS

    surface, coves, corner = _t_piece(radius, 24 if radius == 0.0 else FEA_SEGMENTS)
    load = {"end": RegionLoad((100.0, 0.0, 0.0))}
    near_corner = []

    def record(model, unit):
        vm = unit.von_mises_vertices(unit.coefficients(load))
        X = unit.nodes_m[unit.tets]
        near = np.hypot(X[..., 0] - corner[0], X[..., 2] - corner[1]) < 0.006
        near_corner.append(float(vm[near].max()))

    converge(lambda: tet_mesh(surface, 0.008), E, NU, [Region.ball("top", (0, 0, 0.035), 0.02)],
             [Region.slab("end", (0, 0, -0.09), (0, 0, 1), 1e-7)], [load], tol=0.0, max_levels=2, surfaces=coves,
             on_level=record)
    if radius == 0.0:  # singular: each level adds more than 15 %
        assert near_corner[1] > 1.15 * near_corner[0] and near_corner[2] > 1.15 * near_corner[1]
        assert near_corner[2] > 12e6
    else:
        assert abs(near_corner[2] - near_corner[1]) < 0.05 * near_corner[2]
        assert max(near_corner) < 10e6


def test_a_peak_on_the_rim_of_a_sharp_edges_zone_is_marked():
    """At a sharp re-entrant edge the stress rises without bound into the zone the peak leaves out, so the peak
    lands on that zone's rim, and it is lower than the same part's with the edge rounded (the zone hides the
    corner): the t-piece's level-0 peak is 4.5 MPa on the rim with the sharp edge, 9.2 MPa on a 4 mm fillet,
    and only the first is marked `at_sharp_edge_zone` (the clamp's and the load's rims are excluded zones too,
    but not a corner of the part: they do not mark a peak)."""
    from kneedesign.loads.check import FEA_SEGMENTS

    load = {"end": RegionLoad((100.0, 0.0, 0.0))}
    peaks = []
    for radius, segments in ((0.0, 24), (0.004, FEA_SEGMENTS)):
        surface, coves, _ = _t_piece(radius, segments)
        res = converge(lambda: tet_mesh(surface, 0.008), E, NU, [Region.ball("top", (0, 0, 0.035), 0.02)],
                       [Region.slab("end", (0, 0, -0.09), (0, 0, 1), 1e-7)], [load], max_levels=0, surfaces=coves)
        peaks.append(res.unit.peak(res.unit.coefficients(load)))
    sharp, rounded = peaks
    assert sharp.at_sharp_edge_zone and not rounded.at_sharp_edge_zone
    assert sharp.von_mises_pa < 0.6 * rounded.von_mises_pa


def _face_t_piece(face_radius_m: float, arm_height_m: float = 0.03):
    """The bracket's flange disc (first print, 24 segments) cut flush with the top of a straight-sided strip arm
    standing out of its outer face (x in +-r_c, y to t_f + 30 mm, z in [-r_f, -0.3 r_f]: no top corner), with
    the bracket's own face fillets along the edges x = +-r_c, y = t_f; its coves; the edge's (x, y), z span."""
    from kneedesign.geometry.bracket import face_fillet_cylinders, face_fillets
    from kneedesign.geometry.mesh import box, cylinder, to_trimesh
    from kneedesign.loads.fea import Cylinder
    from kneedesign.params import load_design

    d = load_design("paper_first_print", overrides={"bracket_face_fillet_radius_m": face_radius_m,
                                                    "mesh_segments": 24})
    r_f, t_f = d.bracket_flange_radius_m, d.bracket_flange_thickness_m
    r_c = d.shin_outer_diameter_m / 2 + d.bracket_wall_thickness_m
    z_top = -0.3 * r_f
    flange = cylinder((0, 0, 0), (0, 1, 0), t_f, r_f, 24).trim_by_plane((0, 0, -1), -z_top)
    body = flange + box((-r_c, 0, -r_f), (r_c, t_f + arm_height_m, z_top))
    for wedge, cut in face_fillets(d, 0.0):  # the strip's upper face is the plane z = z_top
        body = body + (wedge - cut)
    z_rim = -np.sqrt((r_f * np.cos(np.pi / 24)) ** 2 - r_c ** 2)
    return to_trimesh(body, "face t-piece"), [Cylinder(*c) for c in face_fillet_cylinders(d)], (r_c, t_f), \
        (z_rim, z_top)


def test_face_fillet_adds_its_closed_form_volume():
    """Along a straight-sided arm the fillet's section is the quarter-round's r^2 (1 - pi/4): full from where
    the ledge is r wide (z_full) up to the arm's top face, tapering to nothing below z_full (at most one
    full section's worth over that stretch); the 24-gon cove cuts 1.1 % less than the circle, which adds
    at most 0.012 r^2 per unit length."""
    r = 0.004
    sharp, _, _, _ = _face_t_piece(0.0)
    filleted, _, (r_c, _), (_, z_top) = _face_t_piece(r)
    assert filleted.is_watertight and filleted.is_winding_consistent
    r_rim = 0.045 * np.cos(np.pi / 24)
    z_full, z_rim = -np.sqrt(r_rim ** 2 - (r_c + r) ** 2), -np.sqrt(r_rim ** 2 - r_c ** 2)
    added = (filleted.volume - sharp.volume) / 2  # per side
    area = r ** 2 * (1 - np.pi / 4)
    assert area * (z_top - z_full) < added < (area + 0.012 * r ** 2) * (z_top - z_full) + area * (z_full - z_rim)


@pytest.mark.parametrize("radius", [0.0, 0.004])
def test_face_fillet_lowers_the_reentrant_peak_and_it_stops_growing(radius):
    """Bending the strip arm sideways (clamped on the flange's drive face), the sharp edge where its side rises
    from the flange's outer face is a 90 deg re-entrant edge: its stress grows as h^-0.456, x 1.37 per level
    (three bisections halve the edge length; 0.90 -> 1.29 -> 1.80 MPa), and the check asks for more than
    15 %, ending above any shoulder's concentration. A 4 mm face fillet holds it (0.93, 0.92, 0.92 MPa): less
    than 5 % from level 1 to 2, at 1.2-2.4 x the beam stress M c / I of the root (0.52 MPa; Peterson's
    shoulder fillet in bending at r/d = 0.12 gives Kt 1.7)."""
    surface, coves, (r_c, t_f), (z_rim, z_top) = _face_t_piece(radius)
    force_n, lever_m = 100.0, 0.03
    load = {"end": RegionLoad((force_n, 0.0, 0.0))}
    width_m = z_top - z_top / 0.3  # the strip's extent along the edge, z in [-r_f, z_top = -0.3 r_f]
    beam_pa = force_n * lever_m * r_c / (width_m * (2 * r_c) ** 3 / 12)
    peaks = []

    def record(model, unit):
        vm = unit.von_mises_vertices(unit.coefficients(load))
        X = unit.nodes_m[unit.tets]  # either edge's middle, away from the rim and the top face
        near = (np.hypot(np.abs(X[..., 0]) - r_c, X[..., 1] - t_f) < 0.006) & (X[..., 2] > z_rim + 0.006) \
            & (X[..., 2] < z_top - 0.006)
        peaks.append(float(vm[near].max()))

    converge(lambda: tet_mesh(surface, 0.008), E, NU, [Region.slab("base", (0, 0, 0), (0, 1, 0), 1e-7)],
             [Region.slab("end", (0, t_f + lever_m, 0), (0, 1, 0), 1e-7)], [load], tol=0.0, max_levels=2,
             surfaces=coves, on_level=record)
    if radius == 0.0:  # singular: each level adds more than 15 %
        assert peaks[1] > 1.15 * peaks[0] and peaks[2] > 1.15 * peaks[1]
        assert peaks[2] > 2.4 * beam_pa
    else:
        assert abs(peaks[2] - peaks[1]) < 0.05 * peaks[2]
        assert 1.2 * beam_pa < peaks[2] < 2.4 * beam_pa


def test_washer_supported_cantilever_matches_beam_theory():
    """The cantilever held by two bolts near its root, as the bracket now is: washer annuli clamped on the
    top and bottom faces, bores free. Away from the bolts the bending stress is statics, M = P (L - x)."""
    from kneedesign.geometry.mesh import box, cylinder, to_trimesh

    holes = (0.005, 0.015)
    bar = box((0, -B / 2, -H / 2), (L, B / 2, H / 2))
    for x in holes:
        bar = bar - cylinder((x, 0.0, -H), (0, 0, 1), 2 * H, 0.0015, 16)
    nodes, tets = tet_mesh(to_trimesh(bar, "bolted bar"), max_edge_m=0.004)
    washers = Region.cylinder("washers", [(x, 0.0, z) for x in holes for z in (-H / 2, H / 2)], (0, 0, 1), 0.0032,
                              1e-4, inner_radius_m=0.00155)
    model = ElasticModel(nodes, tets, E, NU, [washers], [TIP])
    unit = model.unit_stresses()
    X = model.nodes_m[model.tets][..., 0]
    assert not unit.excluded[np.all((X > 0.03) & (X < 0.09), axis=1)].any()  # bores are free: nothing singular
    P = 10.0
    x, sxx = _top_fiber(model, unit.stress(unit.coefficients({"tip": RegionLoad((0.0, 0.0, -P))})), 0.35 * L, 0.8 * L)
    slope, _ = np.polyfit(x, sxx, 1)
    assert slope == pytest.approx(-P * (H / 2) / I, rel=0.05)
    mid = np.abs(x - L / 2) < 0.004
    assert np.mean(sxx[mid]) == pytest.approx(P * (L / 2) * (H / 2) / I, rel=0.05)


def _washer_bar():
    """The cantilever with two 3 mm bolt holes near its root (16-gons, and their true cylinders)."""
    from kneedesign.geometry.mesh import box, cylinder, to_trimesh
    from kneedesign.loads.fea import Cylinder

    holes = (0.005, 0.015)
    bar = box((0, -B / 2, -H / 2), (L, B / 2, H / 2))
    for x in holes:
        bar = bar - cylinder((x, 0.0, -H), (0, 0, 1), 2 * H, 0.0015, 16)
    return to_trimesh(bar, "bolted bar"), holes, [Cylinder((x, 0.0, 0.0), (0, 0, 1), 0.0015, 16, H) for x in holes]


@pytest.mark.parametrize("exclusion", [None, 0.0032])
def test_washer_peak_is_mesh_independent_beyond_the_washer_radius(exclusion):
    """Rigid washers (outer radius a = 3.2 mm) clamp the bar's top and bottom faces. Their rims are singular
    over a zone of about a: with the model's 2 mm exclusion the bending peak sits just inside that
    zone and moves 6 % per level over three levels; leaving out a (the washer model of the load check) it
    settles within 2 % (5.25, 5.25, 5.17, 5.21 MPa over levels 0-3), a little above beam theory at its
    section (the clamp's local concentration; 4.7 MPa there)."""
    surface, holes, cylinders = _washer_bar()
    washer_r = 0.0032
    washers = Region.cylinder("washers", [(x, 0.0, z) for x in holes for z in (-H / 2, H / 2)], (0, 0, 1), washer_r,
                              1e-4, inner_radius_m=0.00155, exclusion_m=exclusion)
    P = 10.0
    case = {"tip": RegionLoad((0.0, 0.0, -P))}
    where = []
    res = converge(lambda: tet_mesh(surface, 0.004), E, NU, [washers], [TIP], [case], tol=0.0, max_levels=2,
                   surfaces=cylinders, on_level=lambda m, u: where.append(u.peak(u.coefficients(case)).location_m))
    changes = [lv.change for lv in res.levels[1:]]
    if exclusion is None:
        assert min(changes) > 0.05
        return
    assert max(changes) < 0.05
    x = where[-1][0]
    assert x >= holes[-1] + 2 * washer_r - 1e-3  # beyond the rim's zone (vertices within it are left out)
    beam = P * (L - x) * (H / 2) / I
    assert beam < res.levels[-1].peaks_pa[0] < 1.15 * beam


def test_convergence_is_judged_on_the_cases_near_the_required_factor():
    """Only the case whose peak reaches `governing_stress_pa` is judged (whatever its share of the top
    peak), and a part whose every case is far from it stops at level 0, converged."""
    tip = {"tip": RegionLoad((0.0, 0.0, -10.0))}
    small = {"tip": RegionLoad(moment_Nm=(0.05, 0.0, 0.0))}  # torsion: a tenth of the peak, coarsely resolved
    build = lambda: tet_mesh(_bar(), max_edge_m=0.008)  # noqa: E731
    res = converge(build, E, NU, [ROOT], [TIP], [tip, small], tol=0.0, max_levels=1, governing_stress_pa=0.0)
    p0, p1 = res.levels[0].peaks_pa, res.levels[1].peaks_pa
    moved = [abs(p1[k] - p0[k]) / p1[k] for k in (0, 1)]
    assert p1[1] < 0.5 * p1[0] and moved[1] > moved[0]  # the old rule (half the top peak) would miss it
    assert res.levels[1].change == pytest.approx(moved[1], rel=1e-9)
    old = converge(build, E, NU, [ROOT], [TIP], [tip, small], tol=0.0, max_levels=1)  # governing_fraction rule
    q0, q1 = old.levels[0].peaks_pa, old.levels[1].peaks_pa
    assert old.levels[1].change == pytest.approx(abs(q1[0] - q0[0]) / q1[0], rel=1e-9)  # the top case only
    far = converge(build, E, NU, [ROOT], [TIP], [tip, small], max_levels=3, governing_stress_pa=1e12)
    assert far.converged and len(far.levels) == 1


def test_a_dropped_pardiso_factor_gives_its_memory_back():
    """MKL keeps a PARDISO factor and its analysis outside Python's heap. The factor's finalizer freed the factor
    only (phase 0): the rest leaked, ~0.3 GB a screening trial, until a 200-trial search's worker reached 12 GB
    and the OOM killer took it. Five factorisations of the same matrix, each dropped: the resident size stays
    (the leak was ~40 MB each on this 24 k-DOF matrix)."""
    pytest.importorskip("pypardiso")
    psutil = pytest.importorskip("psutil")
    import gc

    import scipy.sparse as sp

    n = 20  # a 20^3-node grid Laplacian with 3 DOFs a node, shifted to be definite
    I1, e = sp.identity(n), np.ones(n)
    T = sp.diags([-e[:-1], 2 * e, -e[:-1]], [-1, 0, 1])
    A = sp.kron(sp.kron(T, I1), I1) + sp.kron(sp.kron(I1, T), I1) + sp.kron(sp.kron(I1, I1), T)
    upper = sp.triu(sp.kron(A, sp.identity(3)) + 0.1 * sp.identity(3 * n ** 3), format="csr")
    rss = []
    for _ in range(5):
        factor = fea.SpdFactor(upper, "pardiso", upper=True, precision="single", node_dofs=3)
        assert factor.name == "PARDISO"
        del factor
        gc.collect()
        rss.append(psutil.Process().memory_info().rss)
    assert rss[-1] - rss[0] < 20e6, [f"{r / 1e6:.0f} MB" for r in rss]


def test_pardiso_is_told_where_mkl_is_so_it_does_not_walk_the_prefix():
    """Without PYPARDISO_MKL_RT, every PyPardisoSolver() globbed all of sys.prefix for libmkl_rt (2-5 s each,
    more than the bracket's factorisation); `SpdFactor` now points it at the mkl distribution's own file."""
    import ctypes.util
    import os

    import scipy.sparse as sp

    from kneedesign.loads.fea import SpdFactor

    pytest.importorskip("pypardiso")
    f = SpdFactor(sp.identity(3, format="csr") * 2.0)
    assert f.name == "PARDISO" and np.allclose(f.solve(np.ones(3)), 0.5)
    located = os.environ.get("PYPARDISO_MKL_RT")
    assert ctypes.util.find_library("mkl_rt") or (located and os.path.isfile(located))


def test_unit_stress_cache_writes_through_pid_named_temporaries(tmp_path, cantilever):
    """The .npz goes through a `fsutil` temporary named after this process; a dead process's leftover
    temporary beside it is removed, a live one's and the user's own files stay."""
    import subprocess
    import sys

    from kneedesign.fsutil import HOST_TAG, is_temp_name
    from kneedesign.loads.fea import UnitStresses

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()  # a pid that is surely dead now
    dead = tmp_path / f".x-bracket.npz.tmp-{proc.pid}-{HOST_TAG}-abc123.tmp"
    alive = tmp_path / f".x-bracket.npz.tmp-{__import__('os').getpid()}-{HOST_TAG}-def456.tmp"
    mine = tmp_path / "notes.tmp.npz"
    for p in (dead, alive, mine):
        p.write_bytes(b"partial")
    assert is_temp_name(dead.name)
    unit = cantilever[1]
    unit.save(tmp_path / "x-bracket.npz", converged=True)
    assert not dead.exists() and alive.exists() and mine.read_bytes() == b"partial"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([alive.name, mine.name, "x-bracket.npz"])
    back, meta = UnitStresses.load(tmp_path / "x-bracket.npz")
    assert meta == {"converged": "True"} and np.array_equal(back.tets, unit.tets)


def test_a_surface_with_a_micron_edge_is_refused_before_tetgen():
    """Edges far below a micron (a fillet of a few um) stalled tetgen for 10+ min in an optimiser trial: tet_mesh
    refuses them at once and names the edge; the same box with the extra vertex 10 um in meshes."""
    import time

    from kneedesign.loads.fea import MIN_SURFACE_EDGE_M

    def box_with_a_vertex(offset_m):
        box = trimesh.creation.box((0.02, 0.01, 0.01))
        v, f = box.vertices.copy(), box.faces.copy()
        a, b, c = f[0]
        toward = v[[a, b, c]].mean(axis=0) - v[a]
        p = v[a] + offset_m * toward / np.linalg.norm(toward)  # in face 0, offset_m from its corner a
        v = np.vstack([v, p])
        k = len(v) - 1
        f = np.vstack([f[1:], [[a, b, k], [b, c, k], [c, a, k]]])
        mesh = trimesh.Trimesh(v, f, process=False)
        assert mesh.is_watertight
        return mesh

    t = time.perf_counter()
    with pytest.raises(GeometryError, match=r"FEA surface has an edge of 2e-07 m, below 1e-06 m"):
        tet_mesh(box_with_a_vertex(2e-7), max_edge_m=0.004)
    assert time.perf_counter() - t < 5.0
    nodes, tets = tet_mesh(box_with_a_vertex(10 * MIN_SURFACE_EDGE_M), max_edge_m=0.004)
    assert len(tets) > 0


def test_a_new_case_is_settled_on_the_levels_only_where_they_refined():
    """Two cantilevers side by side in one mesh, each clamped at its root and loaded at its own tip. Refined for
    bar a's tip load, the levels settle a's load scaled (same spot, same relative changes) without a solve, but
    not bar b's: its peak lies where the mesh never changed, so an unchanged peak there says nothing. Refined for
    b, b is settled too."""
    from kneedesign.loads.fea import settled_on

    gap = 0.02
    a, b = _bar(), _bar()
    b.apply_translation((0, gap, 0))
    two = trimesh.util.concatenate([a, b])
    tips = [Region.ball("tip_a", (L, 0, 0), 0.008), Region.ball("tip_b", (L, gap, 0), 0.008)]
    load_a = {"tip_a": RegionLoad((0.0, 0.0, -10.0))}
    load_b = {"tip_b": RegionLoad((0.0, 0.0, -10.0))}
    build = lambda: tet_mesh(two, max_edge_m=0.008)  # noqa: E731
    res = converge(build, E, NU, [ROOT], tips, [load_a], max_levels=4)
    assert res.converged and len(res.previous) == 2 and len(res.levels) >= 3
    levels = [res.unit, *res.previous]
    assert [u.n_elements for u in levels] == [lv.elements for lv in res.levels[::-1][:3]]
    scaled = {"tip_a": RegionLoad((0.0, 0.0, -25.0))}
    assert list(settled_on(levels, [load_a, scaled, load_b])) == [True, True, False]
    # b's peak did not move between the levels (its bar was never refined): the change alone would pass it
    vm = [[p.von_mises_pa for p in u.peaks(np.array([u.coefficients(load_b)]))] for u in levels]
    assert abs(vm[0][0] - vm[1][0]) / vm[0][0] < 0.05
    both = converge(build, E, NU, [ROOT], tips, [load_a, load_b], max_levels=4)
    assert both.converged and list(settled_on([both.unit, *both.previous], [load_a, load_b])) == [True, True]
    assert not settled_on(levels[:1], [load_a]).any()  # one level settles nothing


def test_a_flat_tetrahedron_is_named_not_a_linear_algebra_error():
    """The closed-form assembly inverts each element's Jacobian: a zero-volume tetrahedron (all four vertices in
    one plane) is a GeometryError that says so, not numpy's LinAlgError."""
    nodes = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]], float) * 0.01
    fea._affine_inverse(nodes, np.array([[0, 1, 2, 3]]))  # a proper one inverts
    with pytest.raises(GeometryError, match="flat"):
        fea._affine_inverse(nodes, np.array([[0, 1, 2, 3], [0, 1, 2, 4]]))


def test_a_torus_moves_its_facets_points_onto_the_fillet():
    """`Torus`, the drive-face fillet's true surface: points on its facets (centroids of the faceted quarter torus
    the geometry revolves) are recognised and moved along the tube's radius onto it, by at most the two polygons'
    sagittas; points on the faces it runs into (the drive face beyond it, the cut's wall below it) are not."""
    from kneedesign.geometry.bracket import drive_cut, drive_fillet_torus
    from kneedesign.geometry.mesh import to_trimesh
    from kneedesign.loads.fea import Torus
    from kneedesign.params import load_design

    d = load_design("paper", overrides={"bracket_drive_fillet_radius_m": 0.002})
    torus = Torus(*drive_fillet_torus(d))
    cut = to_trimesh(drive_cut(d), "drive cut")
    c, n = cut.triangles_center, cut.face_normals
    r, y = np.hypot(c[:, 0], c[:, 2]), c[:, 1]
    fillet = (y > -torus.radius_m + 1e-6) & (y < -1e-6) & (r > torus.major_m)
    assert fillet.sum() >= torus.segments * torus.arc_segments
    assert torus.on_facets(c[fillet]).all() and torus.facet_like(c[fillet], n[fillet]).all()
    moved = torus.project(c[fillet])
    tube = np.hypot(np.hypot(moved[:, 0], moved[:, 2]) - torus.major_m, moved[:, 1] - torus.point_m[1])
    np.testing.assert_allclose(tube, torus.radius_m, atol=1e-12)
    sagitta = ((torus.major_m + torus.radius_m) * (1 - np.cos(np.pi / torus.segments))
               + torus.radius_m * (1 - np.cos(np.pi / (4 * torus.arc_segments))))
    assert np.linalg.norm(moved - c[fillet], axis=1).max() <= sagitta
    face = np.array([[0.045, 0.0, 0.0], [0.0, 0.0, -0.03]])  # the drive face short of the fillet
    wall = np.array([[0.052, -0.01, 0.0], [0.0, -0.1, 0.052]])  # the cut's wall below it
    assert not torus.on_facets(face).any() and not torus.on_facets(wall).any()
