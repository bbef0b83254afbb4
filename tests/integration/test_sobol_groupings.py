"""A catenary Sobol' study with several groupings summarises every one of them.

A reduced catenary (3 spans, 2.4 m elements, 4 ms) and 2 base samples: the indices say
nothing at that size, the test checks that the summary of a finished run does not fail on
its own bookkeeping and holds each grouping's table and the run counts.
"""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest
from conftest import CATENARY_FILE, PANTOGRAPH_FILE

from uqcat.cli import main

STUDY = f"""
[study]
name = "sobol-groupings"
seed = 4
[model]
catenary = "{CATENARY_FILE.as_posix()}"
pantograph = "{PANTOGRAPH_FILE.as_posix()}"
n_spans = 3
element_length_m = 2.4
dt_s = 4e-3
[operation]
speed_kmh = 300
uplift_n = 168.47
[errors]
dropper_length = 6.6e-3
support_height = 0.02
[analysis]
method = "sobol"
samples = 2
groups = ["type", "span"]
[outputs]
names = ["nu", "dz_max_mm"]
[report]
spectra_trials = 0
figures = false
[execution]
workers = 2
"""


def test_two_groupings_are_summarised(tmp_path, capsys):
    study = tmp_path / "sobol.toml"
    study.write_text(STUDY)
    out = tmp_path / "out"
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    nu = summary["points"][0]["outputs"]["nu"]
    assert set(nu["sobol_by"]) == {"type", "span"}
    assert set(nu["sobol_by"]["type"]["first"]) == {"dropper_length", "support_height"}
    assert len(nu["sobol_by"]["span"]["first"]) == 3
    # the merged table holds every factor once, and the runs of both groupings
    assert set(nu["sobol"]["first"]) == (set(nu["sobol_by"]["type"]["first"])
                                         | set(nu["sobol_by"]["span"]["first"]))
    assert nu["sobol"]["n_base"] == 2
    # the outputs' moments from the A and B rows of both groupings' base samples
    assert nu["n"] == 2 * 2 * 2
    # the report's histograms draw the same sample: the A and B rows of both groupings
    from uqcat.study import read_run

    run = read_run(out)
    sample, onames = run.sample(0)
    assert run.main_part(0) == "sobol-type"  # the study's first grouping, not "sobol-span"
    assert sample.shape == (2 * 2 * 2, len(onames))
    assert np.mean(sample[:, onames.index("nu")]) == pytest.approx(nu["mean"], rel=1e-12)
    assert nu["sobol"]["n_evaluations"] == 2 * (2 + 2) + 2 * (3 + 2)
    # every grouping's runs count towards the point's trials and its plan
    point = summary["points"][0]
    assert point["n_trials"] == point["n_planned"] == nu["sobol"]["n_evaluations"]
    # the run's wall time is its leg's, kept in the ledger of the first grouping (not the
    # first ledger by name)
    assert len(summary["wall_legs_s"]) == 1
    assert summary["wall_s"] == summary["wall_legs_s"][0]

    # the second grouping cut to one base sample of two, and one run of that sample failed:
    # the run is unfinished, though its first grouping is whole
    with sqlite3.connect(out / "ledger-p000-sobol-span.sqlite") as con:
        con.execute("DELETE FROM trials WHERE idx >= 5")  # one base sample, 3 + 2 runs
        con.execute("UPDATE trials SET status = 'failed', outputs = NULL, "
                    "error = 'diverged: the contact force left its bounds' WHERE idx = 2")
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    assert "the run is unfinished (13 of 18 trials" in capsys.readouterr().err
    point = json.loads((out / "summary.json").read_text())["points"][0]
    assert point["sobol_failed"] == ["sobol-span"]  # no complete base sample is left
    assert set(point["outputs"]["nu"]["sobol_by"]) == {"type"}
    # the point's runs and failures are those of both groupings, not of the first alone
    assert (point["n_trials"], point["n_ok"]) == (13, 12)
    assert point["failures"] == {"diverged": 1}
    assert point["failure_examples"]["diverged"].endswith("left its bounds")
