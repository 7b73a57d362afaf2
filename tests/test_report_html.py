"""`kneedesign report DIR --html`: the load check's stress-field export, the page (escaping, sections, bad input),
and the page rendered in headless Chromium (3D canvas not blank, stress colours drawn, no console error, no
network request).

The FEA solve is stubbed (it takes 10-30 s here): the bracket's "FEA mesh" is its surface joined to its
centroid (one tetrahedron per triangle), with unit-load stresses that are linear in position. A linear stress
field has a convex von Mises norm, so its largest value over the nodes lies on the surface: the exported
surface field must reach exactly the peak that loadcheck.json reports, at the reported location.
"""

from __future__ import annotations

import base64
import io
import json
import os
import select
import shutil
import subprocess
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from kneedesign.cli import main

HOSTILE = ("<script>alert('case')</script>", '"><img src=x onerror=alert(1)>', "blocked & <b>bold</b>")
CORNERS = textwrap.dedent(f"""\
    [[case]]
    name = "{HOSTILE[0]}"
    contact = "knee"
    weight_factor = 1.0
    shank_pitch_deg = [-45, 0, 45]

    [[case]]
    name = '{HOSTILE[1]}'
    contact = "knee"
    weight_factor = 0.5
    impact_factor = 3.0

    [[case]]
    name = "{HOSTILE[2]}"
    contact = "foot"
    kfe_torque_Nm = 80.0
    """)
PA12_Z_PA = 42e6


def _star_unit(mesh, regions: tuple[str, ...], seed: int, scale_pa: float):
    """UnitStresses on the surface joined to its centroid; stress of each unit load linear in position."""
    from kneedesign.loads import fea

    v = np.asarray(mesh.vertices, float)
    c = v.mean(axis=0)
    nodes = np.vstack([v, c])
    tets = np.column_stack([np.full(len(mesh.faces), len(v)), np.asarray(mesh.faces)])
    A = np.random.default_rng(seed).normal(0.0, scale_pa, (6 * len(regions), 6, 3))  # Pa per (N or N m) per m
    unit = np.einsum("uij,mqj->umqi", A, nodes[tets] - c)
    return fea.UnitStresses(nodes, tets, regions, np.tile(c, (len(regions), 1)), unit,
                            np.zeros(len(tets), bool), 0.0)


@pytest.fixture(scope="module")
def reviewed(tmp_path_factory, paper_build):
    """A copy of the paper build with a (stubbed-FEA) load check beside it, and its report.html."""
    import trimesh

    import kneedesign.loads.check as check
    from kneedesign.loads.logs import LoadLog
    from kneedesign.params import load_design
    from kneedesign.report import write_html_report

    root = tmp_path_factory.mktemp("review")
    out = root / "build"
    shutil.copytree(paper_build.out_dir, out)
    corners = root / "corners.toml"
    corners.write_text(CORNERS)
    meshes = {n: trimesh.load(out / "meshes" / f"{n}.stl", force="mesh") for n in ("knee_bracket", "shin")}
    units = {"bracket": _star_unit(meshes["knee_bracket"], ("wheel", "clamp"), 1, 2e5),
             "shin": _star_unit(meshes["shin"], ("end",), 2, 2e4)}
    n = 12
    rng = np.random.default_rng(5)
    q = np.tile([0.0, 0.4, -0.8, 0.0, 0.4, -0.8, 0.0, -0.4, 0.8, 0.0, -0.4, 0.8], (n, 1)).reshape(n, 4, 3)
    log = LoadLog(np.arange(n) * 0.01, q, rng.normal(0, 20, (n, 4, 3)), rng.normal(0, 150, (n, 4, 3)),
                  rng.normal(0, 150, (n, 4, 3)))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(check, "analyse_part", lambda name, *a, **k: check.PartModel(
            name, units[name], True, [], PA12_Z_PA, 15e6, "pa12_sls"))
        res = check.check_design(load_design("paper"), None, out, log=log, corner_path=corners)
    page = write_html_report(out)
    return out, res.report, page


# ------------------------------------------------------------------------------------ the stress-field export
def test_stress_field_reaches_the_reported_peak_at_its_location(reviewed):
    from kneedesign.loads.check import STRESS_FIELD_CASES, STRESS_FIELD_FILE, read_stress_field

    out, report, _ = reviewed
    f = read_stress_field(out / STRESS_FIELD_FILE)
    bracket = [c for c in report["cases"] if not c["name"].endswith("/shin")]
    governing = lambda c: min(c["safety_factor"], c["fatigue_safety_factor"] or np.inf)  # noqa: E731
    worst = sorted(bracket, key=governing)[:STRESS_FIELD_CASES]
    assert list(f["case_names"]) == [c["name"] for c in worst]  # the worst bracket cases, worst first
    assert f["design_hash"] == json.loads((out / "design.json").read_text())["hash"]
    assert len(f["vertices_m"]) == len(np.unique(f["faces"]))  # surface nodes only
    assert not f["singular"].any()  # no element was excluded
    for i, c in enumerate(worst):
        field = f["von_mises_pa"][i]
        at = np.flatnonzero(np.linalg.norm(f["vertices_m"] - np.asarray(c["location_m"]), axis=1) < 1e-6)
        assert len(at) == 1, "the reported peak is not a surface node"
        assert field.max() == pytest.approx(c["max_von_mises_pa"], rel=1e-6)  # float32 storage
        assert field[at[0]] == pytest.approx(c["max_von_mises_pa"], rel=1e-6)
        assert f["safety_factor"][i] == c["safety_factor"] and f["peak_von_mises_pa"][i] == c["max_von_mises_pa"]


def test_nodes_only_singular_elements_touch_are_flagged_and_zero():
    """Two unit cubes of 6 tetrahedra each; the second cube's elements are excluded (singular)."""
    from kneedesign.loads import fea
    from kneedesign.loads.check import PartModel, read_stress_field, stress_field_npz

    corners = np.array([[x, y, z] for x in (0, 1, 2) for y in (0, 1) for z in (0, 1)], float)
    idx = {tuple(p): i for i, p in enumerate(corners.astype(int))}
    tets = []
    for x0 in (0, 1):  # Kuhn's 6 tetrahedra of a cube along its main diagonal
        cube = lambda a, b, c: idx[(x0 + a, b, c)]  # noqa: E731
        for path in ((1, 2, 3), (1, 3, 2), (2, 1, 3), (2, 3, 1), (3, 1, 2), (3, 2, 1)):
            p, t = [0, 0, 0], [cube(0, 0, 0)]
            for axis in path:
                p[axis - 1] = 1
                t.append(cube(*p))
            tets.append(t)
    tets = np.array(tets)
    excluded = np.arange(12) >= 6
    unit = np.zeros((6, 12, 4, 6))
    unit[2, :, :, 2] = 1e6  # Fz: uniaxial sigma_zz of 1 MPa per N everywhere
    us = fea.UnitStresses(corners * 0.01, tets, ("r",), np.zeros((1, 3)), unit, excluded, 0.0)
    case = {"name": "c", "safety_factor": 1.0, "fatigue_safety_factor": None, "max_von_mises_pa": 3e6,
            "location_m": [0.0, 0.0, 0.0]}
    path = Path(tempfile.mkdtemp()) / "f.npz"
    path.write_bytes(stress_field_npz(PartModel("bracket", us, True, [], 1.0, None, "m"),
                                      [(case, {"r": fea.RegionLoad((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), None)})], "h"))
    f = read_stress_field(path)
    x = np.round(f["vertices_m"][:, 0] / 0.01).astype(int)
    np.testing.assert_array_equal(f["singular"], x == 2)  # the far face: only excluded elements touch it
    np.testing.assert_allclose(f["von_mises_pa"][0], np.where(x == 2, 0.0, 3e6), rtol=1e-6)  # |sigma_zz| = 3 MPa
    assert np.isnan(f["fatigue_safety_factor"][0])
    shutil.rmtree(path.parent)


# ------------------------------------------------------------------------------------ the page
def test_page_has_every_section_and_escapes_user_strings(reviewed):
    out, report, page = reviewed
    text = page.read_text()
    assert page == out / "report.html"
    for key in ("view", "design", "masses", "bom", "loadcheck"):
        assert f'<section class="card" id="{key}">' in text
    for bad in HOSTILE:
        assert bad not in text  # neither in the table nor in the 3D view's case menu
    assert "&lt;script&gt;alert(&#x27;case&#x27;)&lt;/script&gt;" in text
    assert "&quot;&gt;&lt;img src=x onerror=alert(1)&gt;" in text
    assert "<script src" not in text and "<link" not in text and "<iframe" not in text  # nothing to fetch
    h8 = json.loads((out / "design.json").read_text())["hash"][:8]
    assert f"knee_bracket_{h8}.stl" in text and "Printed parts" in text  # the export's BOM
    # the design table shows each parameter with its unit
    from kneedesign.params import load_design
    wall_m = load_design("paper").bracket_wall_thickness_m
    assert f'<td class="code">bracket_wall_thickness_m</td><td class="num">{wall_m:g}</td><td>m</td>' in text
    assert f"{report['min_safety_factor']:.2f}" in text


def test_cli_html_on_a_build_and_a_user_file_is_never_overwritten(reviewed, tmp_path, capsys):
    out, _, page = reviewed
    before = page.read_bytes()
    assert main(["report", str(out), "--html"]) == 0  # a page this tool wrote is replaced
    assert "wrote" in capsys.readouterr().out
    assert page.read_bytes() == before  # the same folder gives the same bytes
    mine = tmp_path / "b"
    shutil.copytree(out, mine, ignore=shutil.ignore_patterns("collision"))
    (mine / "report.html").write_text("my notes")
    assert main(["report", str(mine), "--html"]) == 2
    assert "was not written by `kneedesign report`" in capsys.readouterr().err
    assert (mine / "report.html").read_text() == "my notes"


def test_a_load_check_folder_alone_and_a_stock_build(reviewed, stock_build, tmp_path):
    from kneedesign.report import html_report

    out, _, _ = reviewed
    lc = tmp_path / "lc"  # what `kneedesign loadcheck --out DIR` leaves in a folder of its own
    lc.mkdir()
    for f in out.iterdir():
        if f.name == "loadcheck.json" or f.name.startswith("stress_"):
            shutil.copy(f, lc / f.name)
    _, text = html_report(lc)
    assert 'id="view"' in text and 'id="loadcheck"' in text and 'id="design"' not in text
    assert '"name":"bracket (FEA stress)"' in text and '"name":"wheel"' not in text  # the bracket alone
    stock = tmp_path / "stock"
    shutil.copytree(stock_build.out_dir, stock)
    _, text = html_report(stock)
    assert 'id="view"' not in text and "Stock ANYmal C: no printed parts." in text
    assert "<script>" not in text.split("</head>")[0]  # no figure, so no plotly.js
    j = json.loads((stock / "design.json").read_text())
    j["params"]["wheel_radius_m"] = 0.01  # out of range: no BOM, said so, the rest of the page stays
    (stock / "design.json").write_text(json.dumps(j))
    _, text = html_report(stock)
    assert "No BOM:" in text and "wheel_radius_m" in text and 'id="masses"' in text


@pytest.mark.parametrize("damage", ["empty", "design-json", "stress-npz", "loadcheck-json"])
def test_bad_folders_exit_2_in_one_line_and_write_nothing(reviewed, tmp_path, damage, capsys):
    out, _, _ = reviewed
    d = tmp_path / "d"
    if damage == "empty":
        d.mkdir()
    else:
        shutil.copytree(out, d, ignore=shutil.ignore_patterns("collision", "report.html"))
        name = {"design-json": "design.json", "stress-npz": "stress_bracket.npz",
                "loadcheck-json": "loadcheck.json"}[damage]
        data = (d / name).read_bytes()
        (d / name).write_bytes(data[: len(data) // 2])
    before = sorted(p.name for p in d.iterdir())
    assert main(["report", str(d), "--html"]) == 2  # an unexpected exception would fail the test here
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and (str(d) in err), err
    assert sorted(p.name for p in d.iterdir()) == before


# ------------------------------------------------------------------------------------ headless Chromium
class Chromium:
    """Headless Chromium driven over --remote-debugging-pipe (CDP messages are JSON ending in NUL, the
    browser reads fd 3 and writes fd 4). The network goes to a dead proxy: the page must need none."""

    def __init__(self, exe: str):
        self.profile = tempfile.mkdtemp(prefix="kneedesign-chromium-")
        to_child, self._w = os.pipe()
        self._r, from_child = os.pipe()

        def fds():
            a, b = os.dup(to_child), os.dup(from_child)  # above 4: the dup2s cannot overwrite them
            os.dup2(a, 3)
            os.dup2(b, 4)
            os.set_inheritable(3, True)
            os.set_inheritable(4, True)

        args = [exe, "--headless", "--no-sandbox", "--remote-debugging-pipe", f"--user-data-dir={self.profile}",
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-first-run",
                "--no-default-browser-check", "--disable-extensions", "--disable-sync",
                "--disable-background-networking", "--proxy-server=127.0.0.1:9", "about:blank"]
        self.proc = subprocess.Popen(args, preexec_fn=fds, close_fds=False, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_child)
        os.close(from_child)
        self._buf, self._id, self.events = b"", 0, []

    def _message(self, timeout: float) -> dict:
        end = time.monotonic() + timeout
        while b"\0" not in self._buf:
            left = end - time.monotonic()
            if left <= 0:
                raise TimeoutError("no answer from chromium")
            if select.select([self._r], [], [], left)[0]:
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise RuntimeError("chromium closed its pipe")
                self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def send(self, method: str, params: dict | None = None, session: str | None = None, timeout: float = 60.0):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        while True:
            m = self._message(timeout)
            if m.get("id") == self._id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.events.append(m)

    def open(self, url: str, width: int = 1400, height: int = 1000, timeout: float = 60.0) -> str:
        """A new tab on `url`, once its body says data-ready; returns the CDP session id."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        s = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Runtime", "Log", "Page", "Network"):
            self.send(f"{domain}.enable", session=s)
        self.send("Emulation.setDeviceMetricsOverride",
                  {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False}, session=s)
        self.send("Page.navigate", {"url": url}, session=s)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.eval(s, "document.body && document.body.getAttribute('data-ready')"):
                return s
            time.sleep(0.2)
        raise TimeoutError(f"{url}: not ready after {timeout} s")

    def eval(self, session: str, expression: str):
        r = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True}, session=session)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def screenshot(self, session: str, clip: dict | None = None) -> bytes:
        params = {"format": "png", "captureBeyondViewport": clip is not None}
        if clip:
            params["clip"] = dict(clip, scale=1)
        return base64.b64decode(self.send("Page.captureScreenshot", params, session=session)["data"])

    def problems(self) -> list[str]:
        """Console errors, uncaught exceptions, error log entries, dialogs, and requests beyond the file."""
        out = []
        for e in self.events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.consoleAPICalled" and p["type"] in ("error", "assert"):
                out.append(f"console.{p['type']}: {[a.get('value', a.get('description')) for a in p['args']]}")
            elif m == "Runtime.exceptionThrown":
                out.append(f"exception: {p['exceptionDetails'].get('exception', {}).get('description')}")
            elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
                out.append(f"log: {p['entry']['text']}")
            elif m == "Page.javascriptDialogOpening":
                out.append(f"dialog: {p.get('message')}")
            elif m == "Network.requestWillBeSent" and not p["request"]["url"].startswith(("file://", "data:")):
                out.append(f"network: {p['request']['url']}")
        return out

    def close(self) -> None:
        try:
            self.send("Browser.close", timeout=10)
        except (OSError, RuntimeError, TimeoutError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._r)
        os.close(self._w)
        shutil.rmtree(self.profile, ignore_errors=True)


@pytest.fixture(scope="module")
def browser():
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("chromium is not installed (Debian: apt-get install chromium; .ci/run installs it)")
    b = Chromium(exe)
    yield b
    b.close()


def _image(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), float)


def test_build_report_renders_in_headless_chromium(reviewed, browser, tmp_path):
    out, _, page = reviewed
    s = browser.open(page.as_uri())
    assert browser.eval(s, "document.body.getAttribute('data-ready')") == "1"  # every figure drew, no error
    rect = browser.eval(s, """(() => { const c = document.querySelector('#fig-view3d canvas');
        c.scrollIntoView({block: 'center'}); const r = c.getBoundingClientRect();
        return {x: r.left + scrollX, y: r.top + scrollY, width: r.width, height: r.height}; })()""")
    assert rect["width"] > 600 and rect["height"] > 400
    time.sleep(0.3)  # one more frame after the scroll
    shot = browser.screenshot(s, rect)
    (tmp_path / "view3d.png").write_bytes(shot)
    (tmp_path / "page.png").write_bytes(browser.screenshot(s))
    rgb = _image(shot)
    assert rgb.std(axis=(0, 1)).max() > 20, "the 3D canvas is blank"
    sat = rgb.max(axis=2) - rgb.min(axis=2)
    assert (sat > 120).mean() > 0.005, "no stress colours on the bracket"  # parts are grey, viridis is not
    injected = "document.querySelectorAll('img[src=\"x\"]').length + " \
               "[...document.querySelectorAll('b')].filter(e => e.textContent === 'bold').length"
    assert browser.eval(s, injected) == 0  # the hostile case names stayed text
    assert browser.problems() == []


def test_sweep_report_draws_both_figures_in_headless_chromium(tmp_path, paper_build, browser):
    study = tmp_path / "tiny.toml"
    from test_studies import SMALL  # the small study of the sweep tests, with user text to escape

    assert 'name = "small"' in SMALL
    study.write_text("# a comment shown in the page as text: <script>alert(3)</script>\n" + SMALL.replace(
        'name = "small"', 'name = "tiny"\ndescription = "two <b>postures</b> & two slopes"'))
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--quiet", "--no-plots"]) == 0
    assert main(["report", str(out), "--html", "--no-plots"]) == 0  # the ranking is printed as before
    assert not (out / "plots").exists()
    text = (out / "report.html").read_text()
    assert "<script>alert(3)" not in text and "&lt;script&gt;alert(3)&lt;/script&gt;" in text
    assert "two &lt;b&gt;postures&lt;/b&gt; &amp; two slopes" in text
    s = browser.open((out / "report.html").as_uri())
    assert browser.eval(s, "document.body.getAttribute('data-ready')") == "1"
    for key in ("cog-vs-giim", "giim-vs-slope"):  # plotly drew the traces (SVG points or bars)
        n = browser.eval(s, f"document.querySelectorAll('#fig-{key} .main-svg .point').length")
        assert n >= 4, (key, n)
    assert browser.eval(s, "document.querySelectorAll('#fig-view3d').length") == 0  # no build here
    assert browser.problems() == []


def test_design_table_marks_a_change_to_a_quietly_defaulted_parameter(tmp_path):
    """`bracket_face_fillet_radius_m` is left out of Design.as_dict() at its default; a design that sets it still
    differs from its preset, and the design table says so (it compared against as_dict() and missed it)."""
    from kneedesign.params import load_design
    from kneedesign.report.design import design_table_section

    params = {**load_design("paper").as_dict(), "bracket_face_fillet_radius_m": 0.002}
    html = design_table_section(tmp_path, {"preset": "paper", "params": params, "hash": "0" * 64}).body_html
    assert "1 differ from the preset paper" in html
