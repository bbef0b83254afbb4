"""Faults and bad input, tried as a user would: every one gets an exit status, one message
that names the file, key or option, no traceback, and leaves what was in the results folder
as it was. Faults that need a real process (a killed run, a held folder, orphaned workers)
run ``uqcat`` in a subprocess, bounded in time.

The table ``CASES`` holds the faults that need no run before them; the tests after it build
a results folder first (a finished, interrupted or foreign run) and then inject the fault.
Every model here is analytic (microseconds a trial) or a 3-span catenary on a coarse mesh
that fails or is refused before its dynamics, so the module runs in well under two minutes.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from uqcat.cli import main

ROOT = Path(__file__).resolve().parents[2]
CATENARY = ROOT / "models" / "catenary" / "benchmark.toml"
PANTOGRAPH = ROOT / "models" / "pantograph" / "benchmark.toml"
RUN = [sys.executable, "-c",
       "import sys; from uqcat.cli import main; sys.exit(main(sys.argv[1:]))"]

MC = """
[study]
name = "{name}"
seed = 7
[model]
kind = "ishigami"
sleep_s = {sleep}
[analysis]
method = "monte_carlo"
trials = {trials}
[report]
figures = false
[execution]
chunk_size = {chunk}
"""

PCE = """
[study]
name = "ish-pce"
seed = 3
[model]
kind = "ishigami"
[analysis]
method = "pce"
trials = {trials}
order = {order}
[report]
figures = false
"""

CAT = f"""
[study]
name = "cat"
seed = 1
[model]
catenary = "{CATENARY}"
pantograph = "{PANTOGRAPH}"
n_spans = 3
element_length_m = 2.75
{{model}}
[operation]
speed_kmh = 250
[errors]
{{errors}}
[analysis]
method = "monte_carlo"
trials = 3
[report]
spectra_trials = 0
figures = false
"""


def mc_text(*, name: str = "ish-mc", trials: int = 40, sleep: float = 0.0,
            chunk: int = 0) -> str:
    return MC.format(name=name, trials=trials, sleep=sleep, chunk=chunk)


TRANSIENT = ("-journal", "-wal", "-shm")  # SQLite's files beside a ledger in use


def snapshot(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under ``folder`` (the lock file and SQLite's transient files
    excepted)."""
    if not folder.is_dir():
        return {}
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != ".uqcat.lock"
            and not p.name.endswith(TRANSIENT)}


def assert_kept(before: dict[str, str], folder: Path) -> None:
    after = snapshot(folder)
    for name, digest in before.items():
        assert name in after, f"{name} was removed"
        assert after[name] == digest, f"{name} was changed"


def model_file(tmp_path: Path, old: str, new: str, name: str = "cat.toml") -> Path:
    text = CATENARY.read_text()
    assert old in text
    p = tmp_path / name
    p.write_text(text.replace(old, new))
    return p


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Case:
    """A fault: the files to write (name -> text, or bytes), the command line (``{tmp}`` is
    the test folder), the exit status and the words the message must hold."""

    name: str
    argv: list[str]
    status: int
    words: tuple[str, ...]
    files: dict[str, str | bytes] = field(default_factory=dict)
    skip: str | None = None


def _has(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


CASES = [
    # --- study files -------------------------------------------------------------------
    Case("unknown-key", ["check", "{tmp}/s.toml"], 2, ("s.toml", "analysis.trails"),
         {"s.toml": mc_text().replace("trials = 40", "trials = 40\ntrails = 4")}),
    Case("not-toml", ["run", "{tmp}/s.toml", "--out", "{tmp}/out"], 2,
         ("s.toml", "not valid TOML"), {"s.toml": "[study\nname = 1"}),
    Case("binary-study", ["check", "{tmp}/s.toml"], 2, ("s.toml", "not a text file"),
         {"s.toml": bytes(range(256))}),
    Case("study-is-a-folder", ["check", "{tmp}"], 2, ("is a folder",)),
    Case("pce-order-100", ["check", "{tmp}/p.toml"], 2,
         ("p.toml", "analysis.order", "176,851 terms", "trials = 20"),
         {"p.toml": PCE.format(trials=20, order=100)}),
    Case("pce-trials-5", ["run", "{tmp}/p.toml", "--trials", "5", "--out", "{tmp}/out"], 2,
         ("--trials", "at least 10", "pce"), {"p.toml": PCE.format(trials=20, order=1)}),
    Case("pce-trials-too-few-for-order", ["run", "{tmp}/p.toml", "--trials", "12", "--out",
                                          "{tmp}/out"], 2,
         ("--trials", "35 terms"), {"p.toml": PCE.format(trials=50, order=4)}),
    Case("trials-1e12", ["check", "{tmp}/s.toml"], 2,
         ("s.toml", "analysis.trials", "memory", "the limit is"),
         {"s.toml": mc_text(trials=10**12)}),
    Case("trials-1e12-override", ["run", "{tmp}/s.toml", "--trials", str(10**12), "--out",
                                  "{tmp}/out"], 2, ("--trials", "memory", "the limit is"),
         {"s.toml": mc_text()}),
    Case("dropper-length-zero", ["check", "{tmp}/c.toml"], 2,
         ("c.toml", "errors.dropper_length", "positive"),
         {"c.toml": CAT.format(model="", errors="dropper_length = 0.0")}),
    Case("support-height-50-m", ["check", "{tmp}/c.toml"], 2,
         ("c.toml", "errors.support_height", "0.5 m"),
         {"c.toml": CAT.format(model="", errors="support_height = 50.0")}),
    Case("solver-fast", ["check", "{tmp}/c.toml"], 2, ("c.toml", "model.solver", "fast"),
         {"c.toml": CAT.format(model='solver = "fast"', errors="support_height = 0.02")}),
    Case("study-element-length-1e-6", ["check", "{tmp}/c.toml"], 2,
         ("c.toml", "model.element_length_m", "elements", "the limit is"),
         {"c.toml": CAT.format(model="", errors="support_height = 0.02").replace(
             "element_length_m = 2.75", "element_length_m = 1e-6")}),
    Case("study-n-spans-1e8", ["check", "{tmp}/c.toml"], 2,
         ("c.toml", "model.n_spans", "the limit is"),
         {"c.toml": CAT.format(model="", errors="support_height = 0.02").replace(
             "n_spans = 3", "n_spans = 100000000")}),
    # --- model files and ``uqcat simulate`` ---------------------------------------------
    Case("model-n-spans-1e8", ["simulate", "{tmp}/m.toml", str(PANTOGRAPH), "--speed-kmh",
                               "300", "--uplift-n", "170"], 2,
         ("m.toml", "layout.n_spans", "the limit is"),
         {"m.toml": CATENARY.read_text().replace("n_spans = 20", "n_spans = 100000000")}),
    Case("model-element-1e-6", ["simulate", "{tmp}/m.toml", str(PANTOGRAPH), "--speed-kmh",
                                "300", "--uplift-n", "170"], 2,
         ("m.toml", "mesh.element_length_m", "the limit is"),
         {"m.toml": CATENARY.read_text().replace("element_length_m = 0.6",
                                                 "element_length_m = 1e-6")}),
    Case("model-n-spans-2", ["simulate", "{tmp}/m.toml", str(PANTOGRAPH), "--speed-kmh",
                             "300", "--uplift-n", "170"], 2,
         ("m.toml", "layout.n_spans", "at least 3"),
         {"m.toml": CATENARY.read_text().replace("n_spans = 20", "n_spans = 2")}),
    Case("model-binary", ["simulate", "{tmp}/m.toml", str(PANTOGRAPH), "--speed-kmh", "300",
                          "--uplift-n", "170"], 2, ("m.toml", "not a text file"),
         {"m.toml": b"\x80\x81\x00binary"}),
    *[Case(f"simulate-{'-'.join(opts)}", ["simulate", str(CATENARY), str(PANTOGRAPH),
                                          "--speed-kmh", "300", "--uplift-n", "170", *opts],
           2, words)
      for opts, words in [
          (["--speed-kmh", "5000"], ("--speed-kmh", "500")),
          (["--errors", "support_height=50"], ("--errors", "support_height", "0.5 m")),
          (["--errors", "dropper_length=0"], ("--errors", "dropper_length", "positive")),
          (["--errors", "dropper_length=0.01,dropper_length=0.02"],
           ("--errors", "dropper_length", "twice")),
          (["--errors", "dropper_lenght=0.01"], ("--errors", "dropper_lenght")),
          (["--dt", "1"], ("--dt", "0.01 s")),
          (["--dt", "nan"], ("--dt", "nan")),
          (["--dt", "inf"], ("--dt", "inf")),
          (["--dt=-1e-3"], ("--dt", "positive")),
          (["--uplift-n", "nan"], ("--uplift-n",)),
      ]],
    # --- sizing -------------------------------------------------------------------------
    Case("size-sigma-inf", ["size", "mean", "--sigma", "inf", "--d", "0.01"], 2, ("--sigma",)),
    Case("size-d-1e-300", ["size", "mean", "--sigma", "1", "--d", "1e-300"], 2,
         ("--sigma", "--d", "beyond")),
    Case("size-rel-error-tiny", ["size", "variance", "--kurtosis", "3", "--rel-error",
                                 "1e-200"], 2, ("--rel-error", "beyond")),
    Case("size-kurtosis-nan", ["size", "variance", "--kurtosis", "nan", "--rel-error", "0.1"],
         2, ("--kurtosis",)),
    # --- run options and the environment ------------------------------------------------
    Case("retry-failed-without-resume", ["run", "{tmp}/s.toml", "--retry-failed", "--out",
                                         "{tmp}/out"], 2, ("--retry-failed", "--resume"),
         {"s.toml": mc_text()}),
    Case("ray-missing", ["run", "{tmp}/s.toml", "--backend", "ray", "--out", "{tmp}/out"], 2,
         ("--backend ray", "not installed"), {"s.toml": mc_text()},
         skip="ray is installed" if _has("ray") else None),
    Case("ray-missing-check", ["check", "{tmp}/s.toml"], 2,
         ("backend ray", "not installed"),
         {"s.toml": mc_text() + 'backend = "ray"\n'},
         skip="ray is installed" if _has("ray") else None),
    Case("scheduler-unreachable", ["run", "{tmp}/s.toml", "--backend", "dask", "--scheduler",
                                   f"tcp://127.0.0.1:{free_port()}", "--out", "{tmp}/out"], 2,
         ("--scheduler", "tcp://127.0.0.1", "no Dask scheduler"), {"s.toml": mc_text()},
         skip=None if _has("distributed") else "distributed is not installed"),
    Case("scheduler-without-dask", ["run", "{tmp}/s.toml", "--scheduler", "tcp://h:1",
                                    "--out", "{tmp}/out"], 2, ("--scheduler", "--backend dask"),
         {"s.toml": mc_text()}),
    Case("out-is-a-file", ["run", "{tmp}/s.toml", "--out", "{tmp}/s.toml"], 2,
         ("s.toml", "not a folder", "--out"), {"s.toml": mc_text()}),
    Case("out-under-a-file", ["run", "{tmp}/s.toml", "--out", "{tmp}/s.toml/out"], 2,
         ("s.toml/out", "--out"), {"s.toml": mc_text()}),
    Case("out-name-too-long", ["run", "{tmp}/s.toml", "--out", "{tmp}/" + "x" * 300], 2,
         ("x" * 300, "File name too long", "--out"), {"s.toml": mc_text()}),
    Case("workers-zero", ["run", "{tmp}/s.toml", "--workers", "0", "--out", "{tmp}/out"], 2,
         ("--workers",), {"s.toml": mc_text()}),
    Case("report-no-folder", ["report", "{tmp}/nothing"], 2, ("nothing", "no such")),
    Case("report-no-ledger", ["report", "{tmp}"], 2, ("no ledger",)),
]


def _run_main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    status = main(argv)
    cap = capsys.readouterr()
    return status, cap.out, cap.err


def _check_message(err: str, words: tuple[str, ...]) -> None:
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("uqcat: error:")
             or ln.startswith("uqcat: failed:")]
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], f"{w!r} not in {lines[0]!r}"


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fault_table(case: Case, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    if case.skip:
        pytest.skip(case.skip)
    for name, content in case.files.items():
        target = tmp_path / name
        if isinstance(content, bytes):
            target.write_bytes(content)
        else:
            target.write_text(content)
    before = snapshot(tmp_path)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in case.argv]
    t0 = time.perf_counter()
    status, _, err = _run_main(argv, capsys)
    assert status == case.status, err
    _check_message(err, case.words)
    assert_kept(before, tmp_path)
    assert time.perf_counter() - t0 < 30  # refused up front, not after a computation


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="permissions do not bind the superuser")
@pytest.mark.parametrize("where", ["in", "under"])
def test_a_read_only_out_is_named(tmp_path, capsys, where):
    (tmp_path / "s.toml").write_text(mc_text())
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    out = ro if where == "in" else ro / "out"
    try:
        status, _, err = _run_main(["run", str(tmp_path / "s.toml"), "--out", str(out),
                                    "--quiet"], capsys)
    finally:
        ro.chmod(0o700)
    assert status == 2
    _check_message(err, (str(out), "Permission denied", "--out"))


def test_the_same_faults_in_a_real_process_print_no_traceback(tmp_path: Path) -> None:
    """A few rows of the table through the installed entry point (the message goes to
    stderr, the status to the shell)."""
    (tmp_path / "s.toml").write_text(mc_text(trials=10**12))
    p = subprocess.run([*RUN, "check", str(tmp_path / "s.toml")], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2
    _check_message(p.stderr, ("s.toml", "analysis.trials", "memory"))


# --- faults in a folder that holds a run ------------------------------------------------

@pytest.fixture(scope="module")
def finished_once(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished analytic run (made once; tests get copies)."""
    base = tmp_path_factory.mktemp("finished")
    study = base / "a.toml"
    study.write_text(mc_text(name="study-a", trials=40))
    assert main(["run", str(study), "--out", str(base / "out"), "--quiet"]) == 0
    return base


@pytest.fixture
def finished(finished_once: Path, tmp_path: Path,
             capsys: pytest.CaptureFixture[str]) -> tuple[Path, Path]:
    """A copy of the finished run: (study file, results folder)."""
    import shutil

    shutil.copy(finished_once / "a.toml", tmp_path / "a.toml")
    shutil.copytree(finished_once / "out", tmp_path / "out")
    capsys.readouterr()
    return tmp_path / "a.toml", tmp_path / "out"


@pytest.mark.parametrize("damage", ["garbage", "empty", "truncated"])
@pytest.mark.parametrize("command", ["report", "run", "resume"])
def test_a_damaged_ledger_is_named_and_never_overwritten(finished, capsys, damage, command):
    study, out = finished
    ledger = out / "ledger-p000-mc.sqlite"
    data = ledger.read_bytes()
    ledger.write_bytes({"garbage": b"not a database at all " * 100, "empty": b"",
                        "truncated": data[: len(data) // 3]}[damage])
    before = snapshot(out)
    argv = {"report": ["report", str(out)],
            "run": ["run", str(study), "--out", str(out), "--quiet"],
            "resume": ["run", str(study), "--out", str(out), "--resume", "--quiet"]}[command]
    status, _, err = _run_main(argv, capsys)
    assert status == 2, err
    _check_message(err, ("ledger-p000-mc.sqlite", "not a readable uqcat ledger"))
    assert_kept(before, out)


def test_resume_into_the_folder_of_another_study_is_refused_before_any_trial(
        finished, tmp_path, capsys):
    study_a, out = finished
    study_b = tmp_path / "b.toml"
    study_b.write_text(PCE.format(trials=30, order=2))
    before = snapshot(out)
    status, _, err = _run_main(["run", str(study_b), "--out", str(out), "--resume",
                                "--quiet"], capsys)
    assert status == 2
    _check_message(err, (str(out), "another study", "study-a", "--out"))
    assert_kept(before, out)
    assert sorted(p.name for p in out.glob("ledger-*")) == ["ledger-p000-mc.sqlite"]
    # the folder still serves its own study
    assert main(["report", str(out)]) == 0
    assert main(["run", str(study_a), "--out", str(out), "--resume", "--quiet"]) == 0


def test_a_changed_study_file_is_refused_with_the_cli_way_out(finished, capsys):
    study, out = finished
    study.write_text(mc_text(name="study-a", trials=30))  # fewer trials: another run
    before = snapshot(out)
    status, _, err = _run_main(["run", str(study), "--out", str(out), "--resume", "--quiet"],
                               capsys)
    assert status == 2
    _check_message(err, (str(out), "another version", "--out"))
    assert "force" not in err
    assert_kept(before, out)


def test_wall_time_after_a_resume_is_the_sum_of_the_legs(finished, capsys):
    study, out = finished
    first = json.loads((out / "summary.json").read_text())
    assert len(first["wall_legs_s"]) == 1
    assert main(["run", str(study), "--out", str(out), "--resume", "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert len(s["wall_legs_s"]) == 2
    assert s["wall_legs_s"][0] == first["wall_legs_s"][0]
    assert s["wall_s"] == pytest.approx(sum(s["wall_legs_s"]), rel=1e-12)


def test_the_catenary_pce_distribution_is_rebuilt_from_the_definition():
    """The summary fits a catenary PCE on the law the study sampled (it used to give up:
    "the model could not be rebuilt")."""
    import tempfile

    from uqcat.study import load_study
    from uqcat.study.summary import catenary_distribution

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "c.toml"
        p.write_text(CAT.format(model="", errors="support_height = 0.02\ndropper_length = "
                                "{ dist = \"uniform\", lower = -0.01, upper = 0.02 }\n"
                                "support_mode = \"independent\""))
        study = load_study(p)
    model = study.build_model(study.points[0])
    rebuilt = catenary_distribution(study.definition(), model.input_names)
    x = model.distribution.sample(50, seed=1)
    assert len(rebuilt) == len(model.input_names) == x.shape[0]
    np.testing.assert_allclose(rebuilt.pdf(x), model.distribution.pdf(x), rtol=1e-12)
    np.testing.assert_allclose(rebuilt.fwd(x), model.distribution.fwd(x), rtol=1e-12)


def test_a_spacing_error_message_shows_plain_numbers():
    from uqcat.catenary.mesh import build_mesh, nominal_dropper_x
    from uqcat.model.files import load_catenary

    cat = load_catenary(CATENARY)
    x = nominal_dropper_x(cat.layout)
    x[3] = x[2] - 0.1
    with pytest.raises(ValueError) as info:
        build_mesh(cat.layout, cat.element_length, dropper_x=x)
    assert str(info.value) == ("dropper 3 of span 0 at x = 15.9 m is outside its span or "
                               "out of order")


def test_analyses_that_cannot_be_done_are_failures_not_fields():
    from uqcat.study import analysis_problems

    ok = {"index": 0, "label": "a", "n_trials": 5, "n_ok": 5}
    assert analysis_problems({"points": [ok]}) == []
    bad = [{**ok, "pce": {"error": "singular matrix"}},
           {**ok, "index": 1, "label": "b", "n_ok": 0, "failures": {"ValueError": 5},
            "failure_examples": {"ValueError": "ValueError: a dropper of non-positive length"}}]
    problems = analysis_problems({"points": bad})
    assert "point 1 (a): the PCE could not be fitted: singular matrix" in problems
    assert any("point 2 (b): none of its 5 trials" in p and "non-positive length" in p
               for p in problems)


def test_a_sweep_point_whose_trials_all_fail_gives_status_1_and_a_report(tmp_path, capsys):
    """dropper_length errors of 0.5 m on 3 spans: every trial fails; the run says why,
    exits 1 and writes the report of what could be computed (the nominal run)."""
    study = tmp_path / "c.toml"
    study.write_text(CAT.format(model="", errors="dropper_length = 0.5"))
    out = tmp_path / "out"
    status, _, err = _run_main(["run", str(study), "--out", str(out), "--quiet"], capsys)
    assert status == 1
    _check_message(err, ("point 1", "none of its 3 trials", "non-positive length"))
    assert (out / "report.html").is_file()
    before = snapshot(out)
    status, _, err = _run_main(["report", str(out)], capsys)
    assert status == 1
    _check_message(err, ("none of its 3 trials",))
    assert set(before) <= set(snapshot(out))


# --- real processes: locks, kills, workers ----------------------------------------------

def _children(pid: int) -> set[int]:
    """Every living descendant of ``pid`` (from /proc)."""
    parents: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if fields[0] != "Z":
                parents[int(d.name)] = int(fields[1])
    out: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {c for c, p in parents.items() if p in frontier} - out
        out |= frontier
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _wait_for(cond, timeout: float, what: str) -> None:
    t_end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > t_end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.1)


linux = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


def _start(study: Path, out: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen([*RUN, "run", str(study), "--out", str(out), "--quiet", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@linux
def test_a_held_folder_is_refused_and_a_killed_run_leaves_no_stuck_lock(tmp_path):
    from uqcat.study.execution import FolderLock

    study = tmp_path / "s.toml"
    study.write_text(mc_text(trials=90, sleep=1.0, chunk=1))  # a minute and a half
    out = tmp_path / "out"
    first = _start(study, out)
    try:
        _wait_for(lambda: (out / "ledger-p000-mc.sqlite").exists(), 60, "the first run")
        before = snapshot(out)
        second = subprocess.run([*RUN, "run", str(study), "--out", str(out), "--resume",
                                 "--quiet"], capture_output=True, text=True, timeout=60)
        assert second.returncode == 2
        _check_message(second.stderr, (str(out), "another uqcat process",
                                       f"pid {first.pid}", "--out"))
        report = subprocess.run([*RUN, "report", str(out)], capture_output=True, text=True,
                                timeout=60)
        assert report.returncode == 2
        _check_message(report.stderr, (str(out), "another uqcat process"))
        assert first.poll() is None  # the first run went on
        assert set(before) <= set(snapshot(out))
    finally:
        first.kill()
        first.communicate(timeout=30)
    with FolderLock(out):  # free at once after SIGKILL: nothing to clean up by hand
        pass


@linux
def test_workers_are_capped_and_none_outlives_a_killed_run(tmp_path):
    """``uqcat run --workers 1000`` starts at most one loky worker per core, with a warning;
    after SIGKILL of the run, every process it started is gone within a few seconds (the
    workers were busy in chunks of a minute)."""
    from uqcat.uq.runner import available_cores

    study = tmp_path / "s.toml"
    study.write_text(mc_text(trials=40, sleep=3.0, chunk=20))
    run = _start(study, tmp_path / "out", "--workers", "1000")
    try:
        def loky() -> list[int]:
            return [p for p in _children(run.pid) if "LokyProcess" in _cmdline(p)]

        _wait_for(lambda: len(loky()) >= min(2, available_cores()), 60, "the workers")
        time.sleep(1.0)  # the workers are in their chunks
        assert len(loky()) <= available_cores()
        started = _children(run.pid)
    finally:
        run.send_signal(signal.SIGKILL)
        _, err = run.communicate(timeout=30)
    t0 = time.monotonic()
    _wait_for(lambda: not any(_alive(p) for p in started), 10, f"{started} to end")
    assert time.monotonic() - t0 < 5
    assert "uqcat: warning: workers: 1000 asked for" in err
    assert "Traceback" not in err


def test_workers_are_capped_by_cores_and_chunks_with_a_warning():
    from uqcat.uq.analytic import make_analytic
    from uqcat.uq.runner import WorkerCapWarning, available_cores, run_trials

    model = make_analytic("ishigami")
    X = np.zeros((6, 3))
    cores = available_cores()
    with pytest.warns(WorkerCapWarning, match=f"1000 asked for, {cores} used"):
        res = run_trials(model, X, workers=1000, chunk_size=6)
    assert res.workers == 1  # one chunk: no process started
    assert res.backend == "sequential"
    with warnings.catch_warnings():
        warnings.simplefilter("error", WorkerCapWarning)
        res = run_trials(model, X, workers=1, chunk_size=3)
    assert res.workers == 1


def test_the_declared_scipy_floor_has_the_rng_keyword_the_code_passes():
    """uq/sampling.py passes ``rng=`` to the scipy.stats.qmc engines and uq/bootstrap.py to
    scipy.stats.bootstrap: SciPy 1.15 introduced that keyword (SPEC 7; earlier releases take
    ``seed=`` / ``random_state=``), so pyproject.toml must not promise less."""
    import inspect
    import re
    import tomllib

    from scipy.stats import bootstrap, qmc

    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    floor = next(re.fullmatch(r"scipy>=([\d.]+)", d.replace(" ", "")).group(1)
                 for d in deps if d.startswith("scipy"))
    assert tuple(int(x) for x in floor.split(".")[:2]) >= (1, 15)
    for fn in (qmc.LatinHypercube, qmc.Sobol, qmc.Halton, bootstrap):
        assert "rng" in inspect.signature(fn).parameters, fn
