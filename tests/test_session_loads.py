"""Issue 24: planned loads in what the lab runs: the template's loaded rows with their wrench, the time
line's loaded measurements, the report and summary saying what plan.json says."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

import optcal.app as jobs
from optcal.app.setup_loading import parse_setup
from tests.fixture_cache import cached
from tests.helpers import leg_raw

pytestmark = pytest.mark.xdist_group("session_loads")  # its module fixture built once (--dist loadgroup)


@pytest.fixture(scope="module")
def loaded(pytestconfig):
    raw = leg_raw(model={"compliance": True})
    raw["plan"] = {"wrench_N": 40.0, "wrench_Nm": 8.0, "n_loads": 6}
    raw["session"] = {"dwell_s": 2.0}
    # kept between runs: tests/fixture_cache.py
    return cached(pytestconfig, "test_session_loads.loaded", lambda: jobs.plan(parse_setup(raw, "<loads>"), 8, pool=600, seed=1))


def test_the_template_lists_every_loaded_row_with_its_wrench(loaded):
    rows = list(csv.DictReader(io.StringIO(loaded.files()["measurements_template.csv"])))
    wrench = ["fx", "fy", "fz", "mx", "my", "mz"]
    assert {*wrench, "wrench_frame"} <= set(rows[0])
    plan_rows = list(csv.DictReader(io.StringIO(loaded.files()["plan.csv"])))
    assert [r["pose"] for r in rows] == [r["pose"] for r in plan_rows if r.get("measure", "1") == "1"]
    loads = [r for r in rows if "." in r["pose"]]
    assert len(loads) == 6 and all(r["wrench_frame"] == "world" for r in loads)
    for r in loads:  # the wrench to apply, as plan.csv plans it, at the pose it is measured at
        twin = next(p for p in plan_rows if p["pose"] == r["pose"])
        np.testing.assert_allclose([float(r[c]) for c in wrench], [float(twin[c]) for c in wrench])
        base = next(p for p in rows if p["pose"] == r["pose"].split(".")[0])
        assert all(r[q] == base[q] for q in ("q1", "q4", "a1", "a7"))
    assert all(r[c] == "" for r in rows if "." not in r["pose"] for c in wrench)  # unloaded rows: empty
    assert all(r[c] == "" for r in rows for c in "xyzabc")


def test_the_time_line_measures_the_loaded_rows(loaded):
    s = loaded.planned.session
    assert s.n_measurements == s.n_poses + 6
    np.testing.assert_allclose(s.total_time_s, s.move_time_s.sum() + s.n_measurements * s.dwell_s, rtol=1e-12)
    labels = [r["measure"] for r in csv.DictReader(io.StringIO(loaded.files()["session.csv"])) if r["measure"]]
    assert len(labels) == s.n_measurements and sum("." in x for x in labels) == 6
    assert "6 of them loaded" in loaded.summary()
    doc = loaded.to_json()
    assert doc["session"]["n_loaded_measurements"] == 6 and doc["loads"]["n_loaded"] == 6


def test_the_report_and_plan_json_agree_on_the_compliances(loaded):
    doc = loaded.to_json()
    compliance = {f"compliance.{k}": v for k, v in doc["loads"]["predicted_compliance_std"].items()}
    assert all(v is not None for v in compliance.values())
    for name, v in compliance.items():  # plan.json's predicted_std is the loaded design's: the same numbers
        np.testing.assert_allclose(doc["predicted_std"][name], v, rtol=1e-9)
    from optcal.reports.plan_verdict_rules import plan_verdict

    findings = plan_verdict(loaded.planned)
    assert not [f.message for f in findings if "compliance" in f.message and "Not determined" in f.message]
    assert json.loads(json.dumps(doc)) == doc
