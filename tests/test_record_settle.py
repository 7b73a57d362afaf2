"""`kneedesign record --controller crawl` leaves out the gait's start (the blend from the keyframe and the first
period, 1.2 s) and says so in the log's header; the CSV's `#` notes survive a write/read round trip."""

import numpy as np
import pytest

from kneedesign.cli import main
from kneedesign.errors import InputFileError
from kneedesign.loads.logs import LoadLog, read_csv, read_log, write_csv


def test_csv_notes_round_trip_and_line_numbers_count_them(tmp_path):
    rng = np.random.default_rng(0)
    n = 6
    log = LoadLog(np.arange(n) * 0.01 + 1.2, rng.uniform(-0.7, 0.7, (n, 4, 3)), rng.normal(0, 20, (n, 4, 3)),
                  notes=("kneedesign record --scenario uphill --controller crawl", "settle_s = 1.2: a, b; c"))
    path = write_csv(log, tmp_path / "a.csv")
    lines = path.read_text().splitlines()
    assert lines[:2] == ["# kneedesign record --scenario uphill --controller crawl", "# settle_s = 1.2: a, b; c"]
    back = read_csv(path)
    assert back.notes == log.notes
    np.testing.assert_array_equal(back.tau_Nm, log.tau_Nm)
    # an error names the file's own line: the notes count (line 5 = header on 3, second data row)
    row = lines[4].split(",")
    row[3] = "abc"
    (tmp_path / "bad.csv").write_text("\n".join(lines[:4] + [",".join(row)] + lines[5:]) + "\n")
    with pytest.raises(InputFileError, match=r"line 5, column 4"):
        read_csv(tmp_path / "bad.csv")
    with pytest.raises(Exception, match="one line per note"):
        LoadLog([0.0], np.zeros((1, 4, 3)), np.zeros((1, 4, 3)), notes=("a\nb",))


@pytest.fixture(scope="module")
def crawl_logs(paper_build, tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    build = str(paper_build.out_dir)
    args = ["record", "--build-dir", build, "--controller", "crawl", "--slope", "20", "--duration", "1.6",
            "--rate", "100"]
    assert main([*args, "--out", str(d / "default.csv")]) == 0
    assert main([*args, "--settle", "0", "--out", str(d / "all.csv")]) == 0
    return read_log(d / "default.csv"), read_log(d / "all.csv")


def test_crawl_record_leaves_out_its_start_and_says_so(crawl_logs):
    from kneedesign.gaits.params import load_gait

    default, full = crawl_logs
    p = load_gait("crawl")
    settle = p.start_s + p.period_s
    assert default.time_s[0] >= settle - 1e-9 and default.time_s[0] < settle + 0.011  # the next 100 Hz sample
    assert any(n.startswith(f"settle_s = {settle:g}: samples before {settle:g} s are not in this log")
               for n in default.notes)
    assert full.time_s[0] < 0.011 and not any("settle_s" in n for n in full.notes)
    # the same run: the default log is the full log from the settle time on, sample for sample
    tail = full.time_s >= settle - 1e-9
    np.testing.assert_array_equal(default.time_s, full.time_s[tail])
    np.testing.assert_array_equal(default.knee_force_N, full.knee_force_N[tail])
    np.testing.assert_array_equal(default.tau_Nm, full.tau_Nm[tail])


@pytest.mark.parametrize("extra, needle", [
    (["--controller", "crawl", "--duration", "2", "--settle", "2"], "--settle=2.0 s is out of range: valid [0, 2)"),
    (["--controller", "crawl", "--duration", "1"], "leaves no sample after the crawl gait's default settle time 1.2 s"),
    (["--scenario", "crawl", "--settle", "0.5"], "--settle needs --controller"),
])
def test_bad_settle_exits_2_and_writes_nothing(paper_build, tmp_path, capsys, extra, needle):
    out = tmp_path / "never.csv"
    assert main(["record", "--build-dir", str(paper_build.out_dir), *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()
