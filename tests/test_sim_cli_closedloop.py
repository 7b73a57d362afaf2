"""`kneedesign simulate` with a controller, a command and a terrain: the documented output files, the
GIF, and bad closed-loop options refused with exit 2 before anything is written."""

import json

import numpy as np
import pytest

from kneedesign.cli import main
from kneedesign.sim.outputs import TRACE_KEYS


@pytest.fixture(scope="module")
def build_dir(paper_build):
    return str(paper_build.out_dir)


def test_simulate_closed_loop_on_a_terrain_writes_metrics_trace_and_gif(build_dir, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "--build-dir", build_dir, "--posture", "stand", "--kp", "2000", "--duration", "1",
                 "--controller", "sine", "--command", "0.3,0,0.2", "--terrain", "linear_slope",
                 "--terrain-set", "angle_deg=12", "--out", str(out), "--render", "--json"])
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["case"]["command"] == [0.3, 0.0, 0.2]
    assert metrics["cmd_yaw_err_rad_s"] > 0.0 and 0.0 <= metrics["torque_sat_frac"] <= 1.0
    trace = np.load(out / "trace.npz")
    assert sorted(trace.files) == sorted(TRACE_KEYS)
    k = len(trace["time_s"])
    assert trace["joint_target_rad"].shape == (k, 12) and trace["joint_torque_nm"].shape == (k, 12)
    np.testing.assert_allclose(trace["command"], np.tile([0.3, 0.0, 0.2], (k, 1)))
    assert trace["contact_LF_foot"].dtype == bool and trace["giim_rad"].shape == (k,)
    # the sine moves the targets away from the posture
    assert np.ptp(trace["joint_target_rad"], axis=0).max() > 0.1
    assert (out / "run.gif").read_bytes()[:6] == b"GIF89a"
    _check_video(out / "run.mp4", out / "run.gif", trace["time_s"])
    assert (out / "contact_map.png").read_bytes()[:4] == b"\x89PNG"


def _check_video(mp4, gif, time_s):
    """The MP4 is H.264 in real time (a frame every 1/25 s of the traced run) and shows the same
    pictures as the GIF."""
    import av
    from PIL import Image

    with av.open(str(mp4)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == "h264" and (stream.width, stream.height) == (480, 360)
        assert stream.average_rate == 25
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
    assert len(frames) == int((time_s[-1] - time_s[0]) * 25 + 1e-9) + 1
    with Image.open(gif) as im:
        first_gif = np.asarray(im.convert("RGB"), dtype=float)
    # lossy H.264 at crf 20 against the GIF's 256-colour palette: a few grey levels apart on average,
    # while two different pictures of the run differ far more
    assert np.abs(frames[0].astype(float) - first_gif).mean() < 6.0
    assert np.abs(frames[-1].astype(float) - frames[0].astype(float)).mean() > 0.5


@pytest.mark.parametrize("extra, needle", [
    (["--terrain", "moon"], "terrain='moon' is not valid"),
    (["--terrain", "crater", "--terrain-set", "depth=1"], "unknown parameter 'depth'"),
    (["--terrain", "crater", "--terrain-set", "depth_m"], "--terrain-set 'depth_m' is not valid"),
    (["--terrain", "crater", "--terrain-set", "depth_m=-1"], "crater.depth_m=-1 is out of range"),
    (["--command", "1,2"], "--command 1,2"),
    (["--controller", "moonwalk"], "--controller moonwalk is not valid"),
    (["--controller", "policy"], "needs --policy"),
    (["--controller", "policy", "--policy", "missing.onnx"], "missing.onnx: file not found"),
])
def test_bad_closed_loop_options_exit_2_and_write_nothing(build_dir, tmp_path, capsys, extra, needle):
    out = tmp_path / "never"
    assert main(["simulate", "--build-dir", build_dir, "--duration", "1", "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_record_under_a_controller_logs_loads_that_carry_the_robot(build_dir, paper_build, tmp_path, capsys):
    from kneedesign.loads.logs import read_log
    from kneedesign.loads.record import record_controlled
    from kneedesign.sim.control import HoldController

    scene = paper_build.out_dir / "mjcf" / "scene.xml"
    log = record_controlled(scene, "crawl", HoldController(), duration_s=1.0, rate_hz=100.0)
    weight = json.loads((paper_build.out_dir / "design.json").read_text())["mass"]["mjcf_total_kg"] * 9.81
    support = (log.knee_force_N[..., 2] + log.foot_force_N[..., 2]).sum(axis=1)[-20:]  # settled: feet + knees
    np.testing.assert_allclose(support, weight, rtol=0.02)  # at rest the ground carries the weight
    assert np.all(log.knee_force_N[-1, :, 2] > 10.0)  # crawling: every knee wheel carries load
    out = tmp_path / "sine.csv"
    assert main(["record", "--build-dir", build_dir, "--scenario", "stand", "--controller", "sine",
                 "--duration", "0.5", "--out", str(out)]) == 0
    sine = read_log(out)
    assert np.ptp(sine.pos_rad, axis=0).max() > 0.1  # the joints moved
    assert main(["record", "--build-dir", build_dir, "--scenario", "drop", "--controller", "sine",
                 "--out", str(tmp_path / "never.csv")]) == 2
    assert "drop is not available" in capsys.readouterr().err and not (tmp_path / "never.csv").exists()


def test_record_a_gait_uphill_by_default_carries_the_weight_along_the_rotated_gravity(build_dir, paper_build,
                                                                                     tmp_path, capsys):
    """`kneedesign record --controller GAIT --slope S` (no --scenario): the gait from its own posture facing up
    the slope. The creep stands through its first 1.5 s (landing, then blending into the gait, so not quite at
    rest): the ground's force carries the weight and leans uphill by about the slope."""
    from kneedesign.loads.logs import read_log

    out = tmp_path / "creep10.csv"
    assert main(["record", "--build-dir", build_dir, "--controller", "creep", "--slope", "10", "--duration", "1.4",
                 "--rate", "100", "--out", str(out)]) == 0
    log = read_log(out)
    weight = json.loads((paper_build.out_dir / "design.json").read_text())["mass"]["mjcf_total_kg"] * 9.81
    total = (log.knee_force_N + log.foot_force_N).sum(axis=1)[-50:].mean(axis=0)     # last 0.5 s, world
    assert np.linalg.norm(total) == pytest.approx(weight, rel=0.1)
    assert abs(total[1]) < 0.02 * weight
    assert 6.0 < np.degrees(np.arctan2(total[0], total[2])) < 14.0            # uphill (+x) by ~ the slope
    assert main(["record", "--build-dir", build_dir, "--out", str(tmp_path / "never.csv")]) == 2
    assert "--scenario is required without --controller" in capsys.readouterr().err
    assert not (tmp_path / "never.csv").exists()
