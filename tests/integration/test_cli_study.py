"""The study command line end to end on analytic models: run, report from the ledgers alone,
interruption (SIGINT, SIGKILL) and resume, backends, Sobol' indices, summary shape, sizing."""

from __future__ import annotations

import json
import math
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from uqcat.cli import main
from uqcat.uq.analytic import Ishigami
from uqcat.uq.sizing import trials_for_mean, trials_for_variance

ROOT = Path(__file__).resolve().parents[2]
RUN = [sys.executable, "-c", "import sys; from uqcat.cli import main; sys.exit(main(sys.argv[1:]))"]

MC = """
[study]
name = "ish-mc"
seed = 7
[model]
kind = "ishigami"
sleep_s = {sleep}
[analysis]
method = "monte_carlo"
trials = {trials}
[analysis.sizing]
d = [0.2]
[analysis.bootstrap]
sizes = [100, {trials}]
resamples = 200
[analysis.msets]
sets = 4
trials = [20, 40]
source = "{source}"
[outputs]
coverage = [0.9, 0.95]
[execution]
chunk_size = {chunk}
"""


def mc_study(tmp_path: Path, *, trials: int = 400, sleep: float = 0.0, chunk: int = 0,
             source: str = "fresh", name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(MC.format(trials=trials, sleep=sleep, chunk=chunk, source=source))
    return p


def strict_json(path: Path):
    def bad(token):
        raise ValueError(f"non-standard JSON token {token}")

    return json.loads(path.read_text(), parse_constant=bad)


def points_of(out: Path):
    return strict_json(out / "summary.json")["points"]


def test_analytic_study_end_to_end_and_summary_shape(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", str(mc_study(tmp_path)), "--out", str(out), "--quiet"]) == 0
    assert "ish-mc: 640 trials, 0 failed" in capsys.readouterr().out
    s = strict_json(out / "summary.json")
    assert {"study", "seed", "n_trials", "n_failed", "wall_s", "points"} <= set(s)
    assert s["study"] == "ish-mc" and s["seed"] == 7
    assert s["n_trials"] == 400 + 4 * (20 + 40) and s["n_failed"] == 0
    assert isinstance(s["wall_s"], float) and s["wall_s"] > 0
    assert len(s["points"]) == 1
    p = s["points"][0]
    assert "speed_kmh" not in p and "nominal" not in p  # analytic: no operation, no nominal
    assert set(p["outputs"]) == {"y"}
    y = p["outputs"]["y"]
    assert {"mean", "std", "skewness", "kurtosis", "coverage", "lambda_percent"} <= set(y)
    assert set(y["coverage"]) == {"0.9", "0.95"} == set(y["lambda_percent"])
    for low, high in y["coverage"].values():
        assert low < high
    lo, hi = y["coverage"]["0.95"]
    assert y["lambda_percent"]["0.95"] == pytest.approx((hi - lo) / lo * 100)
    # the numbers are those of the ledger's outputs
    from uqcat.uq.ledger import read_ledger

    data = read_ledger(out / "ledger-p000-mc.sqlite")
    assert data.n_trials == 400
    assert y["mean"] == pytest.approx(float(np.mean(data.Y[:, 0])), rel=1e-12)
    assert y["std"] == pytest.approx(float(np.std(data.Y[:, 0], ddof=1)), rel=1e-12)
    assert abs(y["mean"] - Ishigami().mean()) < 4 * y["std"] / math.sqrt(400)
    # Table 5: the first 50 against all
    assert y["first"]["n"] == 50
    assert y["first"]["mean"] == pytest.approx(float(np.mean(data.Y[:50, 0])))
    # sizing: Eq. 8 table from the sample kurtosis, Eq. 6 from its std, bootstrap, M-sets
    sz = p["sizing"]
    assert sz["variance"]["n_trials"][0][0] == trials_for_variance(y["kurtosis"], 0.05, 0.05)
    assert sz["variance"]["mean_trials"][0]["n_trials"] == trials_for_mean(y["std"], 0.2, 0.05)
    assert [r["n"] for r in sz["bootstrap"]["rows"]] == [100, 400]
    for r in sz["bootstrap"]["rows"]:
        assert r["low"] < r["variance"] < r["high"]
    assert np.array(sz["msets"]["means"]).shape == (2, 4)
    msets = read_ledger(out / "ledger-p000-msets.sqlite")
    assert sz["msets"]["means"][0][0] == pytest.approx(float(np.mean(msets.Y[:20, 0])))
    # files
    csv_lines = (out / "trials.csv").read_text().splitlines()
    assert len(csv_lines) == 1 + 640 and csv_lines[0].startswith("point,part,trial,status,y,")
    assert (out / "report.html").stat().st_size > 1000
    assert sorted(f.name for f in (out / "figures").glob("*.png")) == sorted(
        ["coverage-y.png", "pdf-p000-y.png", "convergence-p000-y.png", "bootstrap-p000.png",
         "msets-p000.png"])


def test_a_second_run_needs_resume_and_resume_of_a_finished_run_adds_nothing(tmp_path, capsys):
    study = mc_study(tmp_path, trials=100)
    out = tmp_path / "r"
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 0
    first = points_of(out)
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 2
    assert "pass --resume" in capsys.readouterr().err
    assert main(["run", str(study), "--out", str(out), "--quiet", "--resume"]) == 0
    assert points_of(out) == first
    # fewer trials are another run
    assert main(["run", str(study), "--out", str(out), "--quiet", "--resume",
                 "--trials", "80"]) == 2
    assert "does not belong to this run" in capsys.readouterr().err


def test_a_resumed_monte_carlo_run_grows_by_more_trials_of_its_design(tmp_path, capsys):
    """--resume with more trials (of a Monte Carlo study on random rows) keeps the trials
    recorded and adds the rest, which are those of a run of that size from the start; a
    design whose rows depend on their number (LHS) is another run."""
    from uqcat.uq.ledger import read_ledger

    study = mc_study(tmp_path, trials=100)
    grown, fresh = tmp_path / "grown", tmp_path / "fresh"
    assert main(["run", str(study), "--out", str(grown), "--quiet"]) == 0
    first = read_ledger(grown / "ledger-p000-mc.sqlite")
    study.write_text(study.read_text().replace('name = "ish-mc"',
                                               'name = "ish-mc"\ndescription = "grown"'))
    assert main(["run", str(study), "--out", str(grown), "--quiet", "--resume",
                 "--trials", "150"]) == 0  # a new description too
    assert main(["run", str(study), "--out", str(fresh), "--quiet", "--trials", "150"]) == 0
    a, b = (read_ledger(p / "ledger-p000-mc.sqlite") for p in (grown, fresh))
    assert a.n_trials == b.n_trials == 150
    assert np.array_equal(a.Y[:100], first.Y) and np.array_equal(a.Y, b.Y)
    assert a.metadata["definition"] == b.metadata["definition"]  # the ledger's is the new one
    assert points_of(grown) == points_of(fresh)
    assert main(["run", str(study), "--out", str(grown), "--quiet", "--resume"]) == 2
    assert "does not belong to this run" in capsys.readouterr().err  # 100 < 150 recorded
    lhs = tmp_path / "lhs.toml"
    lhs.write_text(study.read_text().replace('method = "monte_carlo"',
                                             'method = "monte_carlo"\nrule = "lhs"'))
    assert main(["run", str(lhs), "--out", str(tmp_path / "l"), "--quiet"]) == 0
    assert main(["run", str(lhs), "--out", str(tmp_path / "l"), "--quiet", "--resume",
                 "--trials", "150"]) == 2
    assert "does not belong to this run" in capsys.readouterr().err


def test_report_is_rebuilt_from_the_ledgers_alone(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", str(mc_study(tmp_path, trials=200)), "--out", str(out),
                 "--quiet"]) == 0
    before = (out / "summary.json").read_text()
    csv = (out / "trials.csv").read_text()
    figures = sorted(f.name for f in (out / "figures").glob("*.png"))
    for name in ("summary.json", "trials.csv", "report.html"):
        (out / name).unlink()
    shutil.rmtree(out / "figures")
    (tmp_path / "s.toml").unlink()  # no study file either
    assert main(["report", str(out)]) == 0
    assert (out / "summary.json").read_text() == before
    assert (out / "trials.csv").read_text() == csv
    assert sorted(f.name for f in (out / "figures").glob("*.png")) == figures
    assert "<img" in (out / "report.html").read_text()
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "no such results folder" in capsys.readouterr().err


def _committed(ledger: Path) -> int:
    if not ledger.exists():
        return 0
    try:
        con = sqlite3.connect(f"file:{ledger}?mode=ro", uri=True, timeout=5)
        try:
            return int(con.execute("SELECT COUNT(*) FROM trials").fetchone()[0])
        finally:
            con.close()
    except sqlite3.OperationalError:
        return 0


def test_a_report_of_an_unfinished_run_reports_what_it_has(tmp_path, capsys):
    """A run stopped between legs: its ledgers hold 150 of 400 trials and 100 of the 240
    trials of its fresh M-sets. The report is of what they hold, says so, and leaves out the
    M-sets (not computed from short sets) instead of failing."""
    out = tmp_path / "r"
    assert main(["run", str(mc_study(tmp_path)), "--out", str(out), "--quiet"]) == 0
    full = points_of(out)[0]
    for part, keep in (("mc", 150), ("msets", 100)):
        with sqlite3.connect(out / f"ledger-p000-{part}.sqlite") as con:
            con.execute("DELETE FROM trials WHERE idx >= ?", (keep,))
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    err = capsys.readouterr().err
    assert "the run is unfinished (150 of 400 trials" in err and "--resume" in err
    point = points_of(out)[0]
    assert (point["n_trials"], point["n_planned"], full["n_planned"]) == (150, 400, 400)
    assert point["outputs"]["y"]["n"] == 150 != full["outputs"]["y"]["n"]
    assert point["sizing"]["msets"]["unavailable"] == ("4 sets of up to 40 trials need 240 "
                                                       "trials, 100 recorded")
    assert "spread_mean" in full["sizing"]["msets"]
    html_text = (out / "report.html").read_text()
    assert "The run is unfinished" in html_text and "not yet, 4 sets" in html_text
    # while a run holds the folder, its progress is reported elsewhere, the folder untouched
    from uqcat.study.execution import FolderLock

    (out / "summary.json").unlink()
    with FolderLock(out):
        assert main(["report", str(out)]) == 2
        assert f"uqcat report {out} --to FOLDER" in capsys.readouterr().err
        assert main(["report", str(out), "--to", str(tmp_path / "progress")]) == 0
        assert main(["report", str(out), "--to", str(out)]) == 2
        (tmp_path / "a-file").write_text("")
        assert main(["report", str(out), "--to", str(tmp_path / "a-file")]) == 2
        assert "--to" in capsys.readouterr().err
    assert not (out / "summary.json").exists()
    assert points_of(tmp_path / "progress") == [point]
    assert "The run is unfinished" in (tmp_path / "progress" / "report.html").read_text()


def test_a_report_of_an_unfinished_sobol_run_says_so(tmp_path, capsys):
    """Half of a Sobol' design recorded: the indices are those of its complete base samples,
    and the report says the run is unfinished."""
    out = tmp_path / "r"
    assert main(["run", str(ROOT / "studies" / "ishigami-sobol.toml"), "--out", str(out),
                 "--quiet"]) == 0
    full = points_of(out)[0]
    assert full["n_trials"] == full["n_planned"] == 1024 * 5
    with sqlite3.connect(out / "ledger-p000-sobol-inputs.sqlite") as con:
        con.execute("DELETE FROM trials WHERE idx >= 2560")
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    assert "the run is unfinished (2,560 of 5,120 trials" in capsys.readouterr().err
    assert points_of(out)[0]["outputs"]["y"]["sobol"]["n_base"] == 512


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_interrupted_then_resumed_equals_uninterrupted(tmp_path, sig, capsys):
    # 400 trials of 15 ms in chunks of 5: about 6 s, long enough to be interrupted even on
    # a loaded machine (with 200, a starved test process once saw the run end first)
    study = mc_study(tmp_path, trials=400, sleep=0.015, chunk=5, source="sample")
    ref = tmp_path / "ref"
    assert main(["run", str(study), "--out", str(ref), "--quiet"]) == 0
    out = tmp_path / "cut"
    # SIGINT as a terminal's Ctrl-C gives it: a suite started in the background of a shell
    # without job control has SIGINT ignored, which the run would inherit
    proc = subprocess.Popen([*RUN, "run", str(study), "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    ledger = out / "ledger-p000-mc.sqlite"
    deadline = time.monotonic() + 60
    while _committed(ledger) < 20 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    done = _committed(ledger)
    assert 20 <= done < 400
    if sig == signal.SIGINT:
        assert proc.returncode == 130
        assert "interrupted" in err and "--resume" in err and "Traceback" not in err
    else:
        assert proc.returncode == -signal.SIGKILL
    assert not (out / "summary.json").exists()
    # a report of the trials so far says the run is unfinished, and by how much
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    assert f"the run is unfinished ({done:,} of 400 trials" in capsys.readouterr().err
    point = strict_json(out / "summary.json")["points"][0]
    assert (point["n_trials"], point["n_planned"]) == (done, 400)
    assert "The run is unfinished" in (out / "report.html").read_text()
    rc = subprocess.run([*RUN, "run", str(study), "--out", str(out), "--quiet", "--resume"],
                        capture_output=True, text=True, timeout=120).returncode
    assert rc == 0
    assert points_of(out) == points_of(ref)
    assert "The run is unfinished" not in (out / "report.html").read_text()
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    assert "unfinished" not in capsys.readouterr().err
    assert (out / "trials.csv").read_text().count("\n") == (ref / "trials.csv").read_text(
    ).count("\n")


def test_same_summary_with_workers_and_the_dask_backend(tmp_path):
    pytest.importorskip("distributed")
    study = mc_study(tmp_path, trials=300)
    outs = {}
    for label, extra in (("serial", []), ("loky2", ["--workers", "2"]),
                         ("dask2", ["--workers", "2", "--backend", "dask"])):
        outs[label] = tmp_path / label
        assert main(["run", str(study), "--out", str(outs[label]), "--quiet", *extra]) == 0
    ref = points_of(outs["serial"])
    assert points_of(outs["loky2"]) == ref
    assert points_of(outs["dask2"]) == ref
    assert strict_json(outs["dask2"] / "summary.json")["execution"]["backend"] == "dask"


def test_ishigami_sobol_indices_near_the_closed_form(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", str(ROOT / "studies" / "ishigami-sobol.toml"), "--out", str(out),
                 "--quiet"]) == 0
    s = strict_json(out / "summary.json")
    assert s["n_trials"] == 1024 * 5
    sob = s["points"][0]["outputs"]["y"]["sobol"]
    assert {"first", "first_conf", "total", "total_conf"} <= set(sob)
    f = Ishigami()
    for key, exact in (("first", f.first_order()), ("total", f.total_order())):
        assert set(sob[key]) == {"x1", "x2", "x3"}
        for name, value in zip(("x1", "x2", "x3"), exact, strict=True):
            est = sob[key][name]
            # Saltelli/Jansen estimators with N = 1024: within the reported 95 % interval
            assert abs(est - value) <= sob[f"{key}_conf"][name], (key, name, est, value)
            assert abs(est - value) < 0.03, (key, name, est, value)
    # the moments come from the A and B rows: 2048 independent points
    y = s["points"][0]["outputs"]["y"]
    assert abs(y["mean"] - f.mean()) < 4 * math.sqrt(f.variance() / 2048)
    html = (out / "report.html").read_text()
    assert "Sobol&#x27; indices" in html or "Sobol' indices" in html


def test_trials_override_and_sobol_groups_table(tmp_path, capsys):
    p = tmp_path / "g.toml"
    p.write_text('[study]\nname = "g"\nseed = 3\n[model]\nkind = "ishigami"\n'
                 '[analysis]\nmethod = "sobol"\nsamples = 512\n'
                 '[analysis.groups]\nx13 = ["x1", "x3"]\nx2 = ["x2"]\n')
    out = tmp_path / "r"
    assert main(["run", str(p), "--out", str(out), "--quiet", "--trials", "256"]) == 0
    s = strict_json(out / "summary.json")
    assert s["n_trials"] == 256 * (2 + 2)
    sob = s["points"][0]["outputs"]["y"]["sobol"]
    assert set(sob["first"]) == {"x13", "x2"}
    f = Ishigami()
    # the first-order index of the group {x1, x3} is S1 + S3 + S13 = ST1 (x2 acts alone)
    assert sob["first"]["x13"] == pytest.approx(f.total_order()[0], abs=0.08)
    assert sob["total"]["x2"] == pytest.approx(f.total_order()[1], abs=0.08)


def test_sequential_and_pce_analyses(tmp_path):
    seq = tmp_path / "seq.toml"
    seq.write_text('[study]\nname = "q"\nseed = 4\n[model]\nkind = "linear_gaussian"\n'
                   '[analysis]\nmethod = "sequential"\nd = 0.2\npilot = 50\nbatch = 20\n')
    out = tmp_path / "q"
    assert main(["run", str(seq), "--out", str(out), "--quiet"]) == 0
    p = strict_json(out / "summary.json")["points"][0]
    info = p["sequential"]
    assert info["converged"] and info["n_finite"] >= info["n_required"]
    # Eq. 6 with the final S: the run stopped as soon as it had enough trials
    assert info["n_required"] == trials_for_mean(p["outputs"]["y"]["std"], 0.2, 0.05)
    pce = tmp_path / "pce.toml"
    pce.write_text('[study]\nname = "p"\nseed = 5\n[model]\nkind = "ishigami"\n'
                   '[analysis]\nmethod = "pce"\ntrials = 600\norder = 8\n')
    out = tmp_path / "p"
    assert main(["run", str(pce), "--out", str(out), "--quiet"]) == 0
    res = strict_json(out / "summary.json")["points"][0]["pce"]["outputs"]["y"]
    f = Ishigami()
    assert res["first"]["x2"] == pytest.approx(f.first_order()[1], abs=0.05)
    assert res["total"]["x3"] == pytest.approx(f.total_order()[2], abs=0.05)


@pytest.mark.parametrize("argv, expected", [
    (["size", "mean", "--sigma", "0.02", "--d", "0.002", "--alpha", "0.05"], "N = 385"),
    (["size", "mean", "--sigma", "0.02", "--d", "0.002", "--alpha", "0.05", "--sided", "one"],
     "N = 271"),
    (["size", "variance", "--kurtosis", "3", "--rel-error", "0.05", "--alpha", "0.05"],
     "N = 3074"),
    (["size", "variance", "--kurtosis", "3", "--rel-error", "0.01", "--alpha", "0.01"],
     "N = 132698"),
])
def test_size_commands_answer_eq6_and_eq8(capsys, argv, expected):
    # hand computations of uqcat/uq/sizing.py's docstring
    assert main(argv) == 0
    assert capsys.readouterr().out.startswith(expected + " ")


@pytest.mark.parametrize("argv, expected", [
    (["size", "mean", "--sigma", "0.02", "--d", "0", "--alpha", "0.05"], "--d: must be positive"),
    (["size", "mean", "--sigma", "0.02", "--d", "0.1", "--alpha", "1.5"], "--alpha: must lie"),
    (["size", "variance", "--kurtosis", "0.5", "--rel-error", "0.05"], "--kurtosis: a Pearson"),
])
def test_size_rejects_impossible_values(capsys, argv, expected):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err


def test_run_restores_the_sigterm_handler(tmp_path):
    before = signal.getsignal(signal.SIGTERM)
    assert main(["run", str(mc_study(tmp_path, trials=100)), "--out", str(tmp_path / "r"),
                 "--quiet"]) == 0
    assert signal.getsignal(signal.SIGTERM) is before


def test_compare_tabulates_an_output_across_runs(tmp_path, capsys):
    outs = []
    for trials in (100, 200):
        study = mc_study(tmp_path, trials=trials, name=f"s{trials}.toml")
        outs.append(tmp_path / f"r{trials}")
        assert main(["run", str(study), "--out", str(outs[-1]), "--quiet"]) == 0
    capsys.readouterr()
    png = tmp_path / "cmp.png"
    assert main(["compare", *map(str, outs), "--output", "y", "--png", str(png)]) == 0
    table = capsys.readouterr().out.splitlines()
    assert len(table) == 2 + 2 and table[2].startswith("| ish-mc | study | 100 | - |")
    assert png.stat().st_size > 1000
    assert main(["compare", *map(str, outs), "--output", "y", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    for row, out in zip(rows, outs, strict=True):
        y = strict_json(out / "summary.json")["points"][0]["outputs"]["y"]
        assert row["mean"] == y["mean"] and row["coverage"] == y["coverage"]["0.95"]
        assert row["nominal"] is None
    # bad input: exit 2 with the folder and what is missing
    assert main(["compare", str(outs[0]), "--output", "nu"]) == 2
    assert "no output 'nu' (it has y)" in capsys.readouterr().err
    assert main(["compare", str(outs[0]), "--output", "y", "--level", "0.5"]) == 2
    assert "no 0.5 coverage interval" in capsys.readouterr().err
    assert main(["compare", str(tmp_path / "missing")]) == 2
    assert "not a results folder" in capsys.readouterr().err
