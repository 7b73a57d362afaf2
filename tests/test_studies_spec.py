"""Study TOML parsing, validation (exit 2 with file, line and key) and expansion (no simulation)."""

import math
import textwrap

import pytest

from kneedesign.cli import main
from kneedesign.errors import InputFileError
from kneedesign.studies.spec import expand, parse_study

GOOD = textwrap.dedent("""\
    [study]
    name = "t"
    duration_s = 1.0
    seed = 3

    [designs]
    preset = "paper"
    shin_tilt_deg = [0, 7]

    [cases]
    posture = ["stand", "crawl"]
    slope_deg = [0, 20]
    friction = {min = 0.3, max = 1.25, samples = 3}
    heading_deg = {min = 0, max = 360}
    seeds = 2
    """)


def test_cartesian_count_and_unique_ids():
    plan = expand(parse_study(GOOD, "good.toml"))
    assert len(plan.designs) == 2
    # designs x postures x slopes x frictions x seeds (heading is drawn per case, not an axis)
    assert len(plan.cases) == 2 * 2 * 2 * 3 * 2
    assert len({c.case_id for c in plan.cases}) == len(plan.cases)
    assert expand(parse_study(GOOD, "good.toml")).cases == plan.cases  # deterministic


def test_drawn_values_follow_the_study_seed():
    a = parse_study(GOOD, "a.toml").axis("friction").values
    b = parse_study(GOOD.replace("seed = 3", "seed = 4"), "b.toml").axis("friction").values
    assert len(a) == 3 and all(0.3 <= x <= 1.25 for x in a)
    assert a != b


def test_per_case_draws_are_shared_by_designs_and_postures():
    plan = expand(parse_study(GOOD, "good.toml"))
    headings = {}
    for c in plan.cases:
        assert 0.0 <= c.heading_deg <= 360.0
        headings.setdefault((c.slope_deg, c.friction, c.seed), set()).add(c.heading_deg)
    # every design x posture sees the same randomised heading for the same condition and seed
    assert all(len(h) == 1 for h in headings.values())
    assert len({h.pop() for h in headings.values()}) > 1  # and the draws differ between cases


def test_design_groups_restrict_postures():
    text = textwrap.dedent("""\
        [[designs]]
        preset = "stock"
        posture = ["stand"]
        [[designs]]
        preset = "paper"
        posture = ["crawl"]
        [cases]
        slope_deg = [0, 10]
        """)
    plan = expand(parse_study(text, "g.toml"))
    got = {(plan.designs[c.design_index].design.knee, c.posture) for c in plan.cases}
    assert got == {(False, "stand"), (True, "crawl")}
    assert len(plan.cases) == 4


def test_case_id_changes_with_settings():
    a = expand(parse_study(GOOD, "a.toml")).cases[0].case_id
    b = expand(parse_study(GOOD.replace("duration_s = 1.0", "duration_s = 2.0"), "a.toml")).cases[0].case_id
    assert a != b


def _line(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


BAD = [
    # (replace this, with that, expected key text, line marker)
    ('friction = {min = 0.3, max = 1.25, samples = 3}', 'frictoin = [0.5]', "[cases] frictoin", "frictoin"),
    ('slope_deg = [0, 20]', 'slope_deg = [0, 95]', "[cases] slope_deg", "slope_deg"),
    ('slope_deg = [0, 20]', 'slope_deg = []', "[cases] slope_deg", "slope_deg"),
    ('shin_tilt_deg = [0, 7]', 'shin_tilt_deg = [0, 70]', "[designs] shin_tilt_deg", "shin_tilt_deg"),
    ('shin_tilt_deg = [0, 7]', 'shin_tilts = [0, 7]', "[designs] shin_tilts", "shin_tilts"),
    ('posture = ["stand", "crawl"]', 'posture = ["stand", "lying"]', "[cases] posture", "posture"),
    ('friction = {min = 0.3, max = 1.25, samples = 3}', 'friction = {min = 1.0, max = 0.5}', "[cases] friction", "friction"),
    ('friction = {min = 0.3, max = 1.25, samples = 3}', 'friction = {min = 0.3, max = 1.0, samples = 0}', "[cases] friction", "friction"),
    ('duration_s = 1.0', 'duration_s = -1.0', "[study] duration_s", "duration_s"),
    ('seed = 3', 'sede = 3', "[study] sede", "sede"),
    ('seeds = 2', 'seeds = 0', "[cases] seeds", "seeds"),
]


@pytest.mark.parametrize("old,new,key,marker", BAD, ids=[b[1] for b in BAD])
def test_bad_study_exits_2_with_key_and_line(tmp_path, capsys, old, new, key, marker):
    text = GOOD.replace(old, new)
    assert text != GOOD
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["sweep", str(path), "--dry-run", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"{path}:{_line(text, marker)}:" in err, err
    assert key in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_design_cross_check_names_key_and_line(tmp_path, capsys):
    text = GOOD.replace("shin_tilt_deg = [0, 7]", "shin_tilt_deg = [0, 7]\nwheel_radius_m = 0.04")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["sweep", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert f"{path}:{_line(text, 'wheel_radius_m')}:" in err and "wheel_radius_m" in err


def test_unknown_table_and_toml_syntax(tmp_path):
    with pytest.raises(InputFileError, match=r"x\.toml:1: \[sweep\]"):
        parse_study("[sweep]\nname = 'a'\n", "x.toml")
    with pytest.raises(InputFileError, match=r"line 2"):
        parse_study("[study]\nname = \n", "x.toml")


def test_dry_run_counts(tmp_path, capsys):
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    assert main(["sweep", str(path), "--dry-run", "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "designs: 2" in out and "cases: 48 (0 already finished, 48 to run)" in out
    assert "estimated duration:" in out
    assert not (tmp_path / "out").exists()  # a dry run writes nothing


def test_settle_must_be_inside_duration():
    with pytest.raises(InputFileError, match="settle_s"):
        parse_study("[study]\nduration_s = 0.2\nsettle_s = 0.3\n", "s.toml")
    assert math.isclose(parse_study("[study]\n", "s.toml").duration_s, 4.0)


def test_limb_contacts_is_a_bool_that_enters_the_definition_only_when_on():
    off = parse_study(GOOD, "good.toml")
    on = parse_study(GOOD.replace("seed = 3", "seed = 3\nlimb_contacts = true"), "good.toml")
    assert not off.limb_contacts and on.limb_contacts
    assert "limb_contacts" not in off.definition and on.definition["limb_contacts"] is True
    assert on.definition_hash != off.definition_hash
    # case ids do not change: the sensors are passive, the physics is the same
    assert [c.case_id for c in expand(on).cases] == [c.case_id for c in expand(off).cases]
    with pytest.raises(InputFileError, match="limb_contacts"):
        parse_study(GOOD.replace("seed = 3", "seed = 3\nlimb_contacts = 1"), "good.toml")
