"""The README's decomposition figures come from the default build (as the parameter table comes from the code)."""

from __future__ import annotations

from pathlib import Path

from kneedesign.decompose.summary import readme_block, readme_sentence


def test_readme_decomposition_sentence_is_the_default_builds(paper_build):
    block = paper_build.design_json["decomposition"]
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert readme_block(text) == readme_sentence(block), \
        "README decomposition figures are stale: paste the output of `kneedesign decompose --readme`"
    # the sentence states the build's own numbers (the wheel's URDF spheres are what design.json counts)
    urdf = (paper_build.out_dir / paper_build.design_json["files"]["urdf"]).read_text()
    assert urdf.count('name="LF_knee_wheel_sphere_') == block["knee_wheel"]["spheres"]["count"]
    assert f"wheel {block['knee_wheel']['spheres']['count']} spheres" in readme_sentence(block)
