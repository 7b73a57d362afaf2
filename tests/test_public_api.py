"""One public API per package (issue 13): curated `__all__`s, and no module reaching past another's API.

- Every package's `__init__` has an `__all__`, each name of it exists, and `from package import *` works.
- No module of kneedesign/, benchmarks/, scripts/ or studies/ imports a name starting with `_` from a
  package (or a top-level module of kneedesign) other than its own, neither by `from ... import _x` nor as
  `module._x` through an imported module (tests/ may test internals).
- The packages that import their API on first use (their `__init__` gives the measured reason) keep the
  light modules light.
"""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("kneedesign", "benchmarks", "scripts", "studies")
PACKAGES = sorted(".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "kneedesign").rglob("__init__.py"))


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def owner(module: str) -> str:
    """The unit whose private names are its own: `kneedesign.<subpackage>` or `kneedesign.<module>`; a
    module outside kneedesign is its own unit."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "kneedesign" else module


def absolute(node: ast.ImportFrom, path: Path) -> str | None:
    if node.level == 0:
        return node.module
    package = module_name(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    base = package[: len(package) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def is_module(name: str) -> bool:
    rel = ROOT.joinpath(*name.split("."))
    return rel.with_suffix(".py").is_file() or (rel / "__init__.py").is_file()


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_imports(path: Path, text: str | None = None) -> list[str]:
    """`file:line what` for each private name the module at `path` (its text, or `text`) takes from
    another unit."""
    me = owner(module_name(path))
    tree = ast.parse(path.read_text() if text is None else text)
    found, aliases = [], {}  # alias -> imported kneedesign module
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            src = absolute(node, path)
            if not src or src.split(".")[0] != "kneedesign":
                continue
            for a in node.names:
                full = f"{src}.{a.name}"
                if is_module(full):
                    aliases[a.asname or a.name] = full
                target = full if is_module(full) else src
                if private(a.name) and owner(target) != me:
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} from {src} import {a.name}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "kneedesign":
                    if a.asname:
                        aliases[a.asname] = a.name
                    else:  # `import kneedesign.x.y` binds `kneedesign`
                        aliases[a.name.split(".")[0]] = a.name.split(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            dotted, inner = [node.attr], node.value
            while isinstance(inner, ast.Attribute):
                dotted.append(inner.attr)
                inner = inner.value
            if not isinstance(inner, ast.Name) or inner.id not in aliases:
                continue
            chain = [aliases[inner.id], *reversed(dotted)]  # e.g. kneedesign.sim.engine, _case_model
            for k in range(1, len(chain)):
                mod, attr = ".".join(chain[:k]), chain[k]
                if private(attr) and owner(mod) != me:
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} {mod}.{attr}")
                    break
                if not is_module(f"{mod}.{attr}"):
                    break
    return found


def test_no_module_imports_a_private_name_from_another_package():
    found = [hit for d in SCANNED for p in sorted((ROOT / d).rglob("*.py")) for hit in private_imports(p)]
    assert found == []


def test_the_scan_finds_what_it_is_meant_to():
    """The checker itself: each way of reaching a private name is caught, and a package's own use is not."""
    outside = ("from kneedesign.sim.engine import _x, run_cases\nfrom kneedesign.sim import engine\n"
               "import kneedesign.studies.runner as R\nimport kneedesign.loads.check\n"
               "engine._case_model(); R._deal(); kneedesign.loads.check._strength(); engine.__name__\n")
    hits = private_imports(ROOT / "benchmarks" / "probe.py", outside)
    assert [h.split(" ", 1)[1] for h in hits] == [
        "from kneedesign.sim.engine import _x", "kneedesign.sim.engine._case_model",
        "kneedesign.studies.runner._deal", "kneedesign.loads.check._strength"]
    inside = "from kneedesign.sim.engine import _x\nfrom .engine import _y\nfrom ..fsutil import _aside\n"
    hits = private_imports(ROOT / "kneedesign" / "sim" / "probe.py", inside)
    assert [h.split(" ", 1)[1] for h in hits] == ["from kneedesign.fsutil import _aside"]


@pytest.mark.parametrize("package", PACKAGES)
def test_every_package_has_a_curated_all_whose_names_exist(package):
    if package.endswith("mjlab_template"):  # files copied into the export; importing them needs mjlab
        assert importlib.import_module(package).__all__ == []
        return
    mod = importlib.import_module(package)
    names = mod.__all__
    assert names and len(set(names)) == len(names), "empty or repeated names"
    assert not [n for n in names if private(n)]
    missing = [n for n in names if not hasattr(mod, n)]
    assert missing == []
    star: dict = {}
    exec(f"from {package} import *", star)
    assert set(names) <= set(star)


#: light modules of the packages that import their API on first use, and what they must not pull in
LIGHT = ["kneedesign", "kneedesign.cli", "kneedesign.decompose.cache", "kneedesign.decompose._coacd_worker",
         "kneedesign.describe.model", "kneedesign.geometry.layout", "kneedesign.loads.cli", "kneedesign.loads.logs",
         "kneedesign.export.cli", "kneedesign.export.policy_spec", "kneedesign.studies.cli"]
HEAVY = ("trimesh", "manifold3d", "fcl", "mujoco", "scipy")


def test_light_modules_stay_light():
    code = ("import importlib, sys\n"
            f"for m in {LIGHT!r}:\n"
            "    importlib.import_module(m)\n"
            f"print(sorted(h for h in {HEAVY!r} if h in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def test_a_lazy_name_is_the_submodules_object_and_unknown_names_fail():
    import kneedesign.decompose as dec
    from kneedesign.decompose.spheres import fit_spheres

    assert dec.fit_spheres is fit_spheres and "fit_spheres" in dir(dec)
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        dec.nothing_here  # noqa: B018
