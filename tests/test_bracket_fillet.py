"""The arm-flange fillet (`bracket_fillet_radius_m`): validated range, watertight part, exact hulls (on the first
print's 4 mm arm, `paper_first_print`)."""

import numpy as np
import pytest
import trimesh

from kneedesign.errors import ParameterError
from kneedesign.params import load_design


@pytest.fixture(scope="module")
def brackets():
    from kneedesign.geometry.assembly import build_parts

    return {r: build_parts(load_design("paper_first_print", overrides={"bracket_fillet_radius_m": r}))["knee_bracket"]
            for r in (0.0, 0.004)}


def test_fillet_radius_is_validated_against_the_arm():
    load_design("paper_first_print", overrides={"bracket_fillet_radius_m": 0.004})
    with pytest.raises(ParameterError, match=r"bracket_fillet_radius_m=0\.005 is out of range: valid \[0, 0\.00477"):
        load_design("paper_first_print", overrides={"bracket_fillet_radius_m": 0.005})  # the ball would end below the arm's side
    with pytest.raises(ParameterError, match=r"bracket_fillet_radius_m=-0\.001 is out of range"):
        load_design("paper_first_print", overrides={"bracket_fillet_radius_m": -0.001})


def test_filleted_bracket_is_watertight_and_adds_the_fillet_area(brackets):
    sharp, filleted = brackets[0.0].mesh, brackets[0.004].mesh
    assert filleted.is_watertight and filleted.is_winding_consistent and filleted.volume > 0
    # a fillet of radius r in a notch of opening angle phi fills r^2 (cot(phi / 2) - (pi - phi) / 2) of the
    # section; here per side along the flange thickness (the rim's curvature, r / r_f = 0.09, trims a little)
    d = load_design("paper_first_print", overrides={"bracket_fillet_radius_m": 0.004})
    r, r_f = 0.004, d.bracket_flange_radius_m
    r_c = d.shin_outer_diameter_m / 2 + d.bracket_wall_thickness_m
    corner = np.array([r_c, -np.sqrt(r_f ** 2 - r_c ** 2)])
    along_rim = np.array([-corner[1], corner[0]]) / r_f  # tangent at the corner, away from the arm
    phi = np.arccos(along_rim @ np.array([0.0, -1.0]))  # against the arm's side, running down
    area = r ** 2 * (1 / np.tan(phi / 2) - (np.pi - phi) / 2)
    added = filleted.volume - sharp.volume
    assert added == pytest.approx(2 * area * d.bracket_flange_thickness_m, rel=0.2)


def test_filleted_bracket_gets_exact_hulls_within_5_percent(brackets):
    from kneedesign.decompose.hulls import convex_decomposition

    part = brackets[0.004]
    result = convex_decomposition(part.mesh, "knee_bracket", list(part.primitives), use_cache=False)
    assert result.method == "exact"
    assert result.excess_volume_ratio <= 0.05
    # the hulls cover the part: points just inside its surface are inside some hull
    pts, faces = trimesh.sample.sample_surface(part.mesh, 4000, seed=0)
    pts = pts - 1e-5 * part.mesh.face_normals[faces]
    inside = np.zeros(len(pts), bool)
    for h in result.hulls:
        inside |= np.all(np.einsum("pfk,fk->pf", pts[:, None, :] - h.triangles_center[None], h.face_normals)
                         <= 1e-9, axis=1)  # a convex hull: behind every face plane
    assert inside.all()
