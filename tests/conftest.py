"""Shared fixtures: one build of each preset per test session, in a private cache."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def _private_cache(tmp_path_factory):
    """Every test session gets its own $KNEEDESIGN_CACHE so runs never see each other's builds."""
    path = tmp_path_factory.mktemp("kneedesign-cache")
    old = os.environ.get("KNEEDESIGN_CACHE")
    os.environ["KNEEDESIGN_CACHE"] = str(path)
    yield path
    if old is None:
        os.environ.pop("KNEEDESIGN_CACHE", None)
    else:
        os.environ["KNEEDESIGN_CACHE"] = old


@pytest.fixture(scope="session")
def paper_build(tmp_path_factory, _private_cache):
    from kneedesign.build import build_design
    from kneedesign.params import load_design

    return build_design(load_design("paper"), tmp_path_factory.mktemp("paper") / "out", progress=False,
                        render=False)


@pytest.fixture(scope="session")
def stock_build(tmp_path_factory, _private_cache):
    from kneedesign.build import build_design
    from kneedesign.params import load_design

    return build_design(load_design("stock"), tmp_path_factory.mktemp("stock") / "out", progress=False,
                        render=False)


@pytest.fixture(scope="session")
def tilt0_build(tmp_path_factory, _private_cache):
    from kneedesign.build import build_design
    from kneedesign.params import load_design

    d = load_design("paper", overrides={"shin_tilt_deg": 0.0})
    return build_design(d, tmp_path_factory.mktemp("tilt0") / "out", progress=False, render=False)


# Property tests: CI runs a fixed (derandomised) set of examples so a run is reproducible; set
# HYPOTHESIS_PROFILE=explore to search new random examples while developing.
from hypothesis import settings as _hyp_settings  # noqa: E402

_hyp_settings.register_profile("ci", derandomize=True)
_hyp_settings.register_profile("explore", derandomize=False)
_hyp_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session")
def paper_exports(tmp_path_factory, _private_cache):
    """Every export target of the paper design, once per session (tests/test_export*.py read them)."""
    from kneedesign.export.common import TARGETS, export_design
    from kneedesign.params import load_design

    root = tmp_path_factory.mktemp("exports")
    return {t: export_design(load_design("paper"), t, root / t) for t in TARGETS}
