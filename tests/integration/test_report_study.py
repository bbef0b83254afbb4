"""The report: a small catenary study end to end (a pre-sag sweep on a 4-span catenary, 2
trials per point) and analytic studies, rendered in headless Chromium: the page loads without
errors and every figure decodes."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from uqcat.cli import main

ROOT = Path(__file__).resolve().parents[2]
CATENARY = (ROOT / "models" / "catenary" / "benchmark.toml").as_posix()
PANTOGRAPH = (ROOT / "models" / "pantograph" / "benchmark.toml").as_posix()

SMALL = f"""
[study]
name = "small-presag"
seed = 5
[model]
catenary = "{CATENARY}"
pantograph = "{PANTOGRAPH}"
n_spans = 4
[operation]
speed_kmh = 300
uplift_n = 168.47
[sweep]
presag_m = [0.0, 0.02]
[errors]
dropper_length = 6.6e-3
support_height = {{dist = "truncnormal", sigma = 0.02, lower = -0.03, upper = 0.03}}
[analysis]
method = "monte_carlo"
trials = 2
[report]
spectra_trials = 1
[execution]
workers = 2
"""

_PROBE = """<script>
window.addEventListener("error", function (e) {
  var p = document.createElement("pre"); p.className = "probe-error";
  p.textContent = "ERROR " + (e.message || (e.target && e.target.tagName) || "?");
  document.documentElement.appendChild(p);
}, true);
window.addEventListener("load", function () {
  var out = [];
  for (var i = 0; i < document.images.length; i++) {
    var im = document.images[i];
    out.push((im.complete ? 1 : 0) + ":" + im.naturalWidth + "x" + im.naturalHeight);
  }
  var p = document.createElement("pre"); p.id = "probe";
  p.textContent = "PROBE " + document.images.length + " " + out.join(" ") + " END";
  document.body.appendChild(p);
});
</script>"""


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def render(report: Path) -> tuple[list[tuple[int, int, int]], list[str]]:
    """Load the report in headless Chromium; the images' (complete, width, height) and the
    errors the page raised."""
    probe = report.with_name("probe.html")
    html = report.read_text(encoding="utf-8")
    probe.write_text(html.replace("<head>", "<head>" + _PROBE, 1), encoding="utf-8")
    with tempfile.TemporaryDirectory() as profile:
        proc = subprocess.run(
            [chromium(), "--headless", "--no-sandbox", "--disable-gpu",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--no-first-run", f"--user-data-dir={profile}", "--virtual-time-budget=10000",
             "--dump-dom", probe.resolve().as_uri()],
            capture_output=True, text=True, timeout=120)
    probe.unlink()
    dom = proc.stdout
    m = re.search(r"PROBE (\d+) ?(.*?) END", dom)
    assert m, f"the page did not finish loading: {proc.stderr[-2000:]}"
    images = [tuple(int(v) for v in re.split("[:x]", item)) for item in m.group(2).split()]
    assert len(images) == int(m.group(1))
    errors = re.findall(r"ERROR [^<]*", dom.split("</script>")[-1])
    return images, errors


def check_page(out: Path) -> int:
    """Every figure is embedded and decodes; nothing is fetched from elsewhere."""
    report = out / "report.html"
    html = report.read_text(encoding="utf-8")
    pngs = sorted((out / "figures").glob("*.png"))
    assert html.count("<img ") == len(pngs) > 0
    assert html.count('src="data:image/png;base64,') == len(pngs)
    assert not re.search(r'(src|href)="(https?:|file:|//)', html)
    if chromium() is None:
        return len(pngs)
    images, errors = render(report)
    assert errors == []
    assert len(images) == len(pngs)
    for complete, width, height in images:
        assert complete == 1 and width > 100 and height > 100
    return len(pngs)


@pytest.fixture(scope="module")
def catenary_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("catenary")
    study = tmp / "small.toml"
    study.write_text(SMALL)
    out = tmp / "out"
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 0
    return study, out


def test_catenary_study_summary(catenary_run):
    study_path, out = catenary_run
    s = json.loads((out / "summary.json").read_text())
    assert s["study"] == "small-presag" and s["seed"] == 5
    assert s["n_trials"] == 4 and s["n_failed"] == 0
    names = ["nu", "t_cl_percent", "dz_max_mm", "f_max_n", "ss_max_permille",
             "dss_max_permille"]
    assert [p["presag_m"] for p in s["points"]] == [0.0, 0.02]
    from uqcat.study import load_study
    from uqcat.uq.ledger import read_ledger

    study = load_study(study_path)
    for p, point in zip(s["points"], study.points, strict=True):
        assert p["speed_kmh"] == 300.0 and p["uplift_n"] == 168.47
        assert list(p["outputs"]) == names and set(p["nominal"]) == set(names)
        for name in names:
            o = p["outputs"][name]
            assert {"mean", "std", "skewness", "kurtosis", "coverage",
                    "lambda_percent"} <= set(o)
            assert list(o["coverage"]) == ["0.95"]
        # the nominal outputs are those of the model seam's nominal catenary at that point
        model = study.build_model(point)
        assert model.catenary.layout.presag == p["presag_m"]
        assert model.catenary.layout.n_spans == 4
        expected = model.nominal_outputs()
        for name in names:
            assert p["nominal"][name] == pytest.approx(expected[name], rel=1e-9, abs=1e-12)
        data = read_ledger(out / f"ledger-p{p['index']:03d}-mc.sqlite")
        nu = data.Y[:, list(data.output_names).index("nu")]
        assert p["outputs"]["nu"]["mean"] == pytest.approx(float(nu.mean()))
        # the truncated normal errors stay within their bounds
        cols = [i for i, n in enumerate(data.input_names) if n.startswith("support_height")]
        assert cols and np.abs(data.X[:, cols]).max() <= 0.03
        spectra = json.loads((out / p["spectra_file"]).read_text())
        assert len(spectra["trials"]) == 1
        assert len(spectra["nominal"]) == len(spectra["frequency_hz"]) > 10
    # common random numbers: both points saw the same installed catenaries
    x0 = read_ledger(out / "ledger-p000-mc.sqlite").X
    x1 = read_ledger(out / "ledger-p001-mc.sqlite").X
    assert np.array_equal(x0, x1)


def test_catenary_report_shows_every_figure(catenary_run):
    _, out = catenary_run
    names = {f.stem for f in (out / "figures").glob("*.png")}
    assert {"coverage-nu", "presag-nu", "spectrum", "split-nu"} <= names
    assert {f"pdf-p000-{n}" for n in ("nu", "dz_max_mm", "f_max_n")} <= names
    html = (out / "report.html").read_text()
    for text in ("Table 4", "Robust pre-sag", "Fig. 17", "Fig. 18", "Fig. 19", "provenance",
                 "SHA-256", "offline-online", "element length [m]"):
        assert text in html
    assert check_page(out) == len(names)


def test_report_from_the_ledgers_alone_for_a_catenary_study(catenary_run, tmp_path):
    _, out = catenary_run
    copy = tmp_path / "copy"
    copy.mkdir()
    for f in out.iterdir():
        if f.name.startswith(("ledger-", "spectra-")):
            shutil.copy(f, copy / f.name)
    assert main(["report", str(copy)]) == 0
    a = json.loads((out / "summary.json").read_text())
    b = json.loads((copy / "summary.json").read_text())
    assert a["points"] == b["points"]
    assert check_page(copy) > 0


@pytest.mark.parametrize("study", ["ishigami-sobol", "analytic-mc"])
def test_analytic_reports_render(tmp_path, study):
    if study == "ishigami-sobol":
        path = ROOT / "studies" / "ishigami-sobol.toml"
    else:
        path = tmp_path / "mc.toml"
        path.write_text('[study]\nname = "mc"\nseed = 2\n[model]\nkind = "sobol_g"\n'
                        '[analysis]\nmethod = "monte_carlo"\ntrials = 300\n'
                        '[analysis.bootstrap]\n[analysis.msets]\nsets = 3\ntrials = [50, 100]\n'
                        'source = "sample"\n[analysis.sizing]\n')
    out = tmp_path / "r"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    n = check_page(out)
    names = {f.stem for f in (out / "figures").glob("*.png")}
    if study == "ishigami-sobol":
        assert "sobol-p000-y" in names
    else:
        assert {"bootstrap-p000", "msets-p000", "convergence-p000-y"} <= names
    assert n == len(names)


def test_chromium_is_available_for_the_rendering_checks():
    if chromium() is None:
        pytest.skip("no chromium binary on PATH: the reports were checked for embedded, "
                    "self-contained images but not rendered (apt-get install chromium)")
    version = subprocess.run([chromium(), "--version"], capture_output=True, text=True,
                             timeout=60)
    assert "Chromium" in version.stdout
