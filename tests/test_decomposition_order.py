"""The decomposition block's key order is the same whether the sphere fit is fresh or read from the cache."""

from __future__ import annotations

from kneedesign.decompose.parts import fit_sphere_set
from kneedesign.decompose.sphere_metrics import Tread
from kneedesign.decompose.spheres import SphereFitOptions
from kneedesign.decompose.standins import standin_wheel


def _keys(blob):
    """Every key path of a nested dict/list, in order."""
    if isinstance(blob, dict):
        return [(k, _keys(v)) for k, v in blob.items()]
    if isinstance(blob, list):
        return [_keys(v) for v in blob]
    return None


def test_cold_and_warm_sphere_fits_report_the_same_key_order(tmp_path, monkeypatch):
    monkeypatch.setenv("KNEEDESIGN_CACHE", str(tmp_path))
    hull = standin_wheel(radius_m=0.1, width_m=0.04)[0].convex_hull
    tread = Tread((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0.1)
    fit = SphereFitOptions(max_count=16, n_fit_samples=2000)
    cold_spheres, cold = fit_sphere_set(hull, tread, fit, use_cache=True)
    warm_spheres, warm = fit_sphere_set(hull, tread, fit, use_cache=True)  # read back from the cache
    assert list((tmp_path / "decompose").glob("*.npz")), "the first fit was not cached"
    assert cold_spheres.layout, "a ring fit describes its layout"
    assert cold == warm and cold_spheres.layout == warm_spheres.layout
    assert _keys(cold) == _keys(warm)
    assert _keys(cold_spheres.layout) == _keys(warm_spheres.layout)
