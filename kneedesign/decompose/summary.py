"""The README's one-sentence summary of a design's collision decomposition, from its design.json block.

`tests/test_decompose_summary.py` checks the README sentence against the default build, and
`kneedesign decompose --readme` prints it for any design, so the figures cannot go stale.
"""

from __future__ import annotations

from kneedesign.geometry.parts import WHEEL_PART, part_specs

#: The README marks the generated sentence with these comments.
README_START = "<!-- decomposition:start -->"
README_END = "<!-- decomposition:end -->"
#: (part, label) of every decomposed part of the registry, in registry order
HULL_PARTS = tuple((p.name, p.label or p.name) for p in part_specs() if p.sphere_target is not None)


def _percent(ratio: float) -> str:
    return f"{100.0 * ratio:.2g} %"


def readme_sentence(decomposition: dict) -> str:
    """One sentence: the wheel's sphere set and every part's hull quality (design.json `decomposition`)."""
    wheel = decomposition[WHEEL_PART]["spheres"]
    present = [(name, label) for name, label in HULL_PARTS if name in decomposition]
    hulls = {name: decomposition[name]["hulls"] for name, _ in present}
    excess = ", ".join(f"{_percent(hulls[name]['excess_volume_ratio'])} ({label})" for name, label in present)
    return (f"wheel {wheel['count']} spheres, tread coverage {wheel['tread_coverage_1mm']:.3f} within 1 mm, "
            f"protrusion {1e3 * wheel['max_protrusion_m']:.1f} mm; hull excess volume {excess}, at most "
            f"{max(h['count'] for h in hulls.values())} hulls of at most "
            f"{max(h['max_vertices'] for h in hulls.values())} vertices per part.")


def readme_block(readme_text: str) -> str:
    """The sentence between the README's markers (ValueError if they are missing)."""
    try:
        return readme_text.split(README_START, 1)[1].split(README_END, 1)[0]
    except IndexError:
        raise ValueError(f"README has no {README_START} ... {README_END} block") from None
