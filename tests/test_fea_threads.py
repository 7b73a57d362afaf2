"""The FEA mesher (tetgen) beside threaded workers: it leaves the working directory alone (issue 13)."""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest
import trimesh

from kneedesign.errors import GeometryError
from kneedesign.loads.fea import tet_mesh


def _self_intersecting() -> trimesh.Trimesh:
    """Two overlapping boxes as one watertight surface: tetgen refuses it (and used to write its
    tetgen-tmpfile_skipped.face/.node into the working directory)."""
    a, b = trimesh.creation.box((0.02, 0.02, 0.02)), trimesh.creation.box((0.02, 0.02, 0.02))
    b.apply_translation((0.01, 0.01, 0.01))
    return trimesh.util.concatenate([a, b])


def test_two_threads_mesh_at_once_without_changing_or_writing_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    good = trimesh.creation.icosphere(subdivisions=2, radius=0.01)
    bad = _self_intersecting()
    assert bad.is_watertight  # refused by tetgen, not by the watertightness check before it
    serial = tet_mesh(good, max_edge_m=4e-3)
    seen, stop, results = set(), threading.Event(), {}

    def watch() -> None:
        while not stop.is_set():
            seen.add(os.getcwd())

    def mesh(key: str, surface: trimesh.Trimesh) -> None:
        try:
            results[key] = tet_mesh(surface, max_edge_m=4e-3)
        except GeometryError as e:
            results[key] = e

    watcher = threading.Thread(target=watch)
    workers = [threading.Thread(target=mesh, args=(k, s)) for k, s in (("good", good), ("bad", bad), ("again", good))]
    watcher.start()
    for t in workers:
        t.start()
    for t in workers:
        t.join()
    stop.set()
    watcher.join()
    assert seen == {str(tmp_path)}  # no thread ever saw another working directory
    assert list(tmp_path.iterdir()) == []  # and tetgen wrote nothing into it, not even on the refused surface
    for key in ("good", "again"):
        nodes, tets = results[key]
        assert np.array_equal(nodes, serial[0]) and np.array_equal(tets, serial[1])
    assert isinstance(results["bad"], GeometryError) and "tetgen failed" in str(results["bad"])
    with pytest.raises(GeometryError, match="tetgen failed"):
        tet_mesh(bad)
    assert list(tmp_path.iterdir()) == []
