"""Rules of the code base itself (issue 13's small items): one definition of the shared names, every
atomic write through kneedesign.fsutil, MUJOCO_GL left alone on import."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kneedesign import fsutil

ROOT = Path(__file__).resolve().parents[1]
SOURCE_DIRS = ("kneedesign", "benchmarks", "scripts", "studies", "robot_description")


def _sources():
    for d in SOURCE_DIRS:
        yield from sorted((ROOT / d).rglob("*.py"))


def _assigned_names(path: Path) -> set[str]:
    """Names bound at module level by an assignment (not by an import)."""
    names = set()
    for node in ast.parse(path.read_text()).body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        names |= {t.id for t in targets if isinstance(t, ast.Name)}
    return names


@pytest.mark.parametrize("name", ["LEGS", "POSTURES", "JOINT_NAMES"])
def test_shared_names_are_defined_once(name):
    where = [str(p.relative_to(ROOT)) for p in _sources() if name in _assigned_names(p)]
    assert where == ["kneedesign/names.py"]


def _calls(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            f = node.func
            yield node, (f.value.id if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) else None,
                         f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None))


#: renames that are no temp-then-rename write: moving a finished staged export file in, moving a damaged
#: results store aside
RENAMES_THAT_ARE_NO_WRITE = {("kneedesign/export/common.py", "replace"), ("kneedesign/studies/store.py", "rename")}


def test_atomic_writes_go_through_fsutil():
    """No temp-then-rename outside fsutil: no mkstemp, and os.replace / os.rename only where a finished
    file is moved (listed above)."""
    found = []
    for p in _sources():
        rel = str(p.relative_to(ROOT))
        if rel == "kneedesign/fsutil.py":
            continue
        for node, (owner, fn) in _calls(p):
            if (owner, fn) in (("tempfile", "mkstemp"), ("tempfile", "NamedTemporaryFile")) or (
                    owner == "os" and fn in ("replace", "rename") and (rel, fn) not in RENAMES_THAT_ARE_NO_WRITE):
                found.append(f"{rel}:{node.lineno} {owner}.{fn}")
    assert found == []


def test_a_killed_load_checks_stress_temporary_is_cleaned_by_the_next_save(tmp_path):
    """fea.UnitStresses.save writes through a pid-named temporary; a dead process's leftover goes, a live
    one's (this process's) and a user's file stay."""
    from kneedesign.loads.fea import UnitStresses

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    target = tmp_path / "stress_bracket.npz"
    leftover = tmp_path / f"{fsutil.temp_prefix(target.name).replace(str(os.getpid()), str(dead.pid))}abc123.tmp.npz"
    leftover.write_bytes(b"half a file")
    mine = fsutil.temp_file_beside(target, ".tmp.npz")
    user = tmp_path / ".stress_bracket.npz.mine"
    user.write_bytes(b"user")
    assert fsutil.is_temp_name(leftover.name) and fsutil.is_temp_name(mine.name)
    us = UnitStresses(np.zeros((4, 3)), np.array([[0, 1, 2, 3]]), ("a",), np.zeros((1, 3)),
                      np.ones((6, 1, 4, 6)), np.zeros(1, bool), 0.001)
    us.save(target, converged=True)
    assert not leftover.exists() and mine.exists() and user.read_bytes() == b"user"
    back, meta = UnitStresses.load(target)
    assert meta["converged"] == "True" and np.array_equal(back.unit_stress_pa, us.unit_stress_pa)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([target.name, mine.name, user.name])


def test_replacing_leaves_nothing_when_the_writer_fails(tmp_path):
    target = tmp_path / "plot.png"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with fsutil.replacing(target, ".tmp.png") as tmp:
            assert tmp.name.endswith(".tmp.png") and fsutil.is_temp_name(tmp.name)
            tmp.write_bytes(b"half")
            raise RuntimeError("writer failed")
    assert [p.name for p in tmp_path.iterdir()] == ["plot.png"] and target.read_bytes() == b"old"


def test_importing_kneedesign_leaves_mujoco_gl_unset():
    """MUJOCO_GL is chosen where rendering starts (kneedesign.offscreen), never on import."""
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    code = ("import os, kneedesign, kneedesign.sim, kneedesign.sim.cli, kneedesign.sim.render, kneedesign.render, "
            "kneedesign.cli; print(repr(os.environ.get('MUJOCO_GL')))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "None"


def test_rendering_after_mujoco_was_imported_without_mujoco_gl_gets_egl():
    """The simulation imports mujoco first (it then reads MUJOCO_GL, unset); the renderer still gets EGL."""
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    code = ("import os, kneedesign.sim, mujoco\n"
            "from mujoco.rendering.classic import gl_context\n"
            "before = gl_context.GLContext.__module__\n"
            "from kneedesign.offscreen import use_offscreen_gl\n"
            "print(before, use_offscreen_gl(), gl_context.GLContext.__module__)\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    before, gl, after = out.stdout.split()
    assert before != "mujoco.egl" and (gl, after) == ("egl", "mujoco.egl")


def test_a_users_mujoco_gl_is_kept(monkeypatch):
    from kneedesign.offscreen import use_offscreen_gl

    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert use_offscreen_gl() == "osmesa" and os.environ["MUJOCO_GL"] == "osmesa"


def test_tolerances_are_named_in_one_module():
    """No bare tiny float (below 1e-10: a tolerance or a division guard, not a unit factor) outside
    kneedesign/tolerances.py; each tolerance there has a docstring saying what it is for."""
    from kneedesign import tolerances

    bare = []
    for p in sorted((ROOT / "kneedesign").rglob("*.py")):
        rel = str(p.relative_to(ROOT))
        if rel == "kneedesign/tolerances.py" or "mjlab_template" in rel:  # the template is copied verbatim
            continue
        for n in ast.walk(ast.parse(p.read_text())):
            if isinstance(n, ast.Constant) and isinstance(n.value, float) and 0 < abs(n.value) < 1e-10:
                bare.append(f"{rel}:{n.lineno} {n.value!r}")
    assert bare == []
    text = (ROOT / "kneedesign" / "tolerances.py").read_text().splitlines()
    for name in tolerances.__all__:
        line = next(i for i, t in enumerate(text) if t.startswith(f"{name} = "))
        assert text[line + 1].startswith('"""') and len(text[line + 1]) > 40, name
        assert isinstance(getattr(tolerances, name), float) and getattr(tolerances, name) > 0


#: file names in the code that are no citation (a ROS 2 bag's own metadata file)
NOT_CITATIONS = {"metadata.yaml"}
CITED = re.compile(r"[A-Za-z0-9_./-]+\.(?:yaml|yml)\b|[A-Za-z0-9_./-]+\.README\.md\b")


def _citations(path: Path) -> list[str]:
    return [m for m in CITED.findall(path.read_text()) if m not in NOT_CITATIONS]


def test_cited_sources_are_files_in_the_repo():
    """Every data file the code, the xacro and the cad/ TOML cite for a number is a repo path that exists
    (the numbers' provenance is copied into robot_description/sources/ and cad/sources/)."""
    files = [*sorted((ROOT / "kneedesign").rglob("*.py")), *sorted((ROOT / "robot_description").rglob("*.py")),
             *sorted((ROOT / "robot_description").rglob("*.xacro")), *sorted((ROOT / "cad").rglob("*.toml"))]
    cited = {(str(p.relative_to(ROOT)), c) for p in files for c in _citations(p)}
    missing = sorted((where, c) for where, c in cited if not (ROOT / c).is_file())
    assert missing == []
    for module in ("kneedesign/params.py", "kneedesign/geometry/layout.py"):
        assert any(where == module for where, _ in cited), module


def test_the_properties_xacro_is_what_its_generator_makes_from_the_copied_sources(tmp_path, monkeypatch):
    """robot_description/scripts/gen_properties.py, run on robot_description/sources/anymal_c_lumped.yaml,
    writes the shipped anymal_c_properties.xacro to the byte."""
    import runpy

    script = ROOT / "robot_description" / "scripts" / "gen_properties.py"
    shipped = (ROOT / "robot_description" / "urdf" / "anymal_c_properties.xacro").read_bytes()
    ns = runpy.run_path(str(script))  # not as __main__: main() is called with our own destination below
    written = {}
    monkeypatch.setattr(Path, "write_text", lambda self, text, *a, **k: written.setdefault(self.name, text))
    ns["main"](str(ROOT / "robot_description" / "sources" / "anymal_c_lumped.yaml"))
    assert written["anymal_c_properties.xacro"].encode() == shipped


def _unexplained_lazy_imports(source: str, package: str = "kneedesign") -> list[int]:
    """Line numbers of imports of `package` inside a function without a ``# lazy: <why>`` comment on the
    statement's lines or in the comment lines just above it (a group of imports under one comment shares
    it). Imports at module or class level are not lazy."""
    lines = source.splitlines()
    tree = ast.parse(source)
    import_lines: set[int] = set()
    for n in ast.walk(tree):
        if isinstance(n, (ast.Import, ast.ImportFrom)):
            import_lines.update(range(n.lineno, n.end_lineno + 1))

    def internal(n) -> bool:
        if isinstance(n, ast.ImportFrom):
            return n.level > 0 or (n.module or "").split(".")[0] == package
        return any(a.name.split(".")[0] == package for a in n.names)

    def explained(n) -> bool:
        if any("# lazy:" in lines[i - 1] for i in range(n.lineno, n.end_lineno + 1)):
            return True
        i = n.lineno - 1
        while i >= 1 and (lines[i - 1].lstrip().startswith("#") or i in import_lines):
            if "# lazy:" in lines[i - 1]:
                return True
            i -= 1
        return False

    bad = []

    def walk(node, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if in_function and isinstance(child, (ast.Import, ast.ImportFrom)) and internal(child) \
                    and not explained(child):
                bad.append(child.lineno)
            walk(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    walk(tree, False)
    return bad


def test_the_lazy_import_check_finds_an_unexplained_one_and_accepts_explained_ones():
    src = ("from kneedesign import params\n"
           "def f():\n"
           "    import json\n"
           "    from kneedesign.build import build_design\n"            # 4: no reason given
           "    from . import sim  # lazy: mujoco, +1 s\n"
           "    # lazy: trimesh, +3 s on import\n"
           "    from ..geometry import parts\n"
           "    from ..geometry import mesh\n"                          # shares the comment above
           "\n"
           "    from .x import y\n"                                     # 10: a blank line ends the group
           "class C:\n"
           "    from kneedesign import errors\n")
    assert _unexplained_lazy_imports(src) == [4, 10]


def test_internal_imports_inside_functions_say_why_they_are_lazy():
    """Top-level imports unless a lazy import is measured to matter (issue 13): every kneedesign import inside
    a function carries ``# lazy: <why, with the measured figure>``."""
    bad = [f"{p.relative_to(ROOT)}:{line}" for p in sorted((ROOT / "kneedesign").rglob("*.py"))
           if "mjlab_template" not in str(p) for line in _unexplained_lazy_imports(p.read_text())]
    assert bad == []
