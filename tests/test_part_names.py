"""Part names live in the registry (`geometry.parts`): other modules name parts through it, not by strings."""

from __future__ import annotations

import ast
import io
import tokenize
from pathlib import Path

from kneedesign.decompose.summary import readme_sentence
from kneedesign.geometry.parts import PARTS, TREAD_RING_PART, WHEEL_PART

PKG = Path(__file__).resolve().parents[1] / "kneedesign"
#: "shin" and "foot" double as the load check's FEA model names and the contact kinds ("knee"/"foot"),
#: so the test looks for the names that are only part names
NAMES = {"knee_wheel", "knee_bracket", "tread_ring"}


def _offending_literals(path: Path) -> list[str]:
    out = []
    for tok in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
        if tok.type != tokenize.STRING:
            continue
        prefix = tok.string[: len(tok.string) - len(tok.string.lstrip("rbfuRBFU"))].lower()
        if "f" in prefix:
            hit = any(n in tok.string for n in NAMES)  # a name inside an f-string (a generated geom name)
        else:
            try:
                hit = ast.literal_eval(tok.string) in NAMES
            except (ValueError, SyntaxError):
                hit = False
        if hit:
            out.append(f"{path.relative_to(PKG.parent)}:{tok.start[0]}: {tok.string}")
    return out


def test_no_module_outside_geometry_names_a_part_by_string():
    files = [p for p in PKG.rglob("*.py") if "geometry" not in p.relative_to(PKG).parts
             and p.name != "params.py"]  # params.py: the `tread_ring` parameter, not the part
    assert len(files) > 50
    found = [hit for p in files for hit in _offending_literals(p)]
    assert found == []
    assert NAMES <= {p.name for p in PARTS}  # the test looks for the registry's own names


def _decomposition(parts):
    hulls = {"count": 3, "max_vertices": 40, "excess_volume_ratio": 0.05}
    block = {"urdf_collision": "spheres", "mjcf_collision": "hulls"}
    for name in parts:
        block[name] = {"spheres": {"count": 64, "tread_coverage_1mm": 0.995, "max_protrusion_m": 0.0012},
                       "hulls": hulls}
    return block


def test_readme_sentence_lists_the_decomposed_parts_of_the_registry():
    base = readme_sentence(_decomposition([WHEEL_PART, "knee_bracket", "shin"]))
    assert base.startswith("wheel 64 spheres, tread coverage 0.995 within 1 mm, protrusion 1.2 mm;")
    assert "5 % (wheel), 5 % (bracket), 5 % (shin), at most 3 hulls" in base
    ring = readme_sentence(_decomposition([WHEEL_PART, "knee_bracket", "shin", TREAD_RING_PART]))
    assert "5 % (shin), 5 % (tread ring), at most" in ring
