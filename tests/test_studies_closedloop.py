"""Studies with controller / command / terrain axes (issue 14): old case ids unchanged, random commands
seeded and shared by every design and posture, bad tables named, and a tiny closed-loop sweep."""

import math
import sqlite3

import pytest

from kneedesign.errors import InputFileError
from kneedesign.studies.runner import engine_case, run_study
from kneedesign.studies.spec import expand, parse_study
from kneedesign.studies.worker import BuiltDesign

BASE = ('[study]\nname = "t"\nduration_s = 0.6\nsample_hz = 50\nseed = 3\nhold_kp_nm_rad = 2000\n'
        '[designs]\npreset = "paper"\nshin_tilt_deg = [0, 7]\n'
        '[cases]\nposture = ["stand", "crawl"]\nslope_deg = [0, 20]\nseeds = 2\n')


def test_default_axes_leave_case_ids_and_the_definition_as_before():
    old = parse_study(BASE)
    same = parse_study(BASE + 'controller = "hold"\ncommand = [0, 0, 0]\nterrain = "plane"\n')
    assert [c.case_id for c in expand(old).cases] == [c.case_id for c in expand(same).cases]
    assert old.definition_hash == same.definition_hash
    more = parse_study(BASE + 'controller = ["hold", "sine"]\nterrain = ["plane", "crater"]\n')
    assert len(expand(more).cases) == 4 * len(expand(old).cases)
    assert more.definition_hash != old.definition_hash


def test_random_commands_follow_the_case_seed_and_are_shared_by_designs_and_postures():
    spec = parse_study(BASE + 'command = "random"\ncommand_speed_m_s = [0.2, 0.5]\ncommand_yaw_rad_s = [-0.1, 0.1]\n')
    plan = expand(spec)

    def command(pc):
        from kneedesign.sim.engine import Posture

        b = BuiltDesign("h", {}, "", {pc.posture: Posture("p", (), 0.4)})
        return tuple(engine_case(pc, b, spec).command_at([0.0])[0])

    by_seed = {}
    for pc in plan.cases:
        by_seed.setdefault(pc.seed, set()).add(command(pc))
    assert len(by_seed) == 4 and all(len(v) == 1 for v in by_seed.values())  # one command per seed
    cmds = [next(iter(v)) for v in by_seed.values()]
    assert len(set(cmds)) == 4
    for vx, vy, yaw in cmds:
        assert 0.2 <= math.hypot(vx, vy) <= 0.5 and -0.1 <= yaw <= 0.1


@pytest.mark.parametrize("extra, needle", [
    ('controller = ["moonwalk"]\n', "[cases] controller: 'moonwalk' is not valid"),
    ('controller = ["policy"]\n', '"policy" needs a [policy] table'),
    ('command = [1, 2]\n', "[cases] command"),
    ('terrain = ["moon"]\n', "[cases] terrain: 'moon' is not valid"),
    ('terrain = ["crater"]\n[terrain.crater]\ndepth_m = -2\n', "[terrain.crater] depth_m"),
])
def test_bad_closed_loop_keys_name_the_table_and_key(extra, needle):
    with pytest.raises(InputFileError) as e:
        parse_study(BASE + extra, "s.toml")
    assert needle in str(e.value)


def test_a_closed_loop_sweep_stores_controller_command_and_terrain(tmp_path, paper_build):
    study = tmp_path / "cl.toml"
    study.write_text('[study]\nname = "cl"\nduration_s = 0.6\nsample_hz = 50\nhold_kp_nm_rad = 2000\n'
                     '[designs]\npreset = "paper"\n'
                     '[cases]\nposture = ["crawl"]\ncontroller = ["hold", "sine"]\ncommand = [0.2, 0.0, 0.0]\n')
    summary = run_study(study, tmp_path / "out", progress=False, plots=False, log=lambda m: None)
    assert summary.n_run == 2 and summary.n_failed == 0
    con = sqlite3.connect(tmp_path / "out" / "results.sqlite")
    rows = con.execute("SELECT controller, command, terrain, cmd_lin_err_m_s, contact_frac_LF_knee FROM cases "
                       "ORDER BY controller").fetchall()
    assert [r[:3] for r in rows] == [("hold", "0.2,0,0", "plane"), ("sine", "0.2,0,0", "plane")]
    assert rows[0][3] == pytest.approx(0.2, abs=0.01)  # a held posture does not follow the command
    assert rows[0][4] is None and rows[1][4] is not None  # the closed loop has the per-limb sensors


def test_design_groups_name_their_controllers_and_run_only_their_own_pairs():
    text = ('[study]\nname = "g"\nduration_s = 0.6\n'
            '[[designs]]\npreset = "stock"\nposture = ["stand"]\ncontroller = ["trot"]\n'
            '[[designs]]\npreset = "paper"\nposture = ["crawl"]\ncontroller = ["sine"]\n'
            '[[designs]]\npreset = "paper"\nposture = ["stand"]\ncontroller = ["creep"]\n'
            '[cases]\nslope_deg = [0, 20]\nseeds = 2\n')
    plan = expand(parse_study(text))
    arms = sorted({(plan.designs[c.design_index].design.preset, c.posture, c.controller) for c in plan.cases})
    # the paper design is in two groups: their pairs, not crawl x creep and stand x sine
    assert arms == [("paper", "crawl", "sine"), ("paper", "stand", "creep"), ("stock", "stand", "trot")]
    assert len(plan.cases) == 3 * 2 * 2
    old = parse_study(text.replace('controller = ["trot"]\n', "").replace('controller = ["sine"]\n', "")
                      .replace('controller = ["creep"]\n', ""))
    assert old.definition_hash != parse_study(text).definition_hash
    assert "controllers" not in str(old.definition["groups"])          # old studies keep their hash
    with pytest.raises(InputFileError, match=r"\[\[designs\]\] #3 controller: 'gallop' is not valid"):
        parse_study(text.replace('"creep"', '"gallop"'), "s.toml")
