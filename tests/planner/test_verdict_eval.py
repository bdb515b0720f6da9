"""Calibration metrics with known answers, the reliability plot, and the verdicts
evaluation condition end to end (shipped model, two held-out seeds)."""

from __future__ import annotations

import json

import pytest

from dreamplan.evaluation.metrics import expected_calibration_error, reliability_bins


def test_ece_known_answers():
    # perfectly calibrated: in the 0.25 bin one of four is right, in the 1.0 bin all are
    conf = [0.25] * 4 + [1.0] * 3
    correct = [True, False, False, False, True, True, True]
    assert expected_calibration_error(conf, correct) == pytest.approx(0.0)
    # always sure, right half the time: off by 0.5
    assert expected_calibration_error([1.0, 1.0], [True, False]) == pytest.approx(0.5)
    # two bins, weighted by how many predictions fall in each: (2 * 0.1 + 2 * 0.3) / 4
    assert expected_calibration_error([0.9, 0.9, 0.7, 0.7], [True, True, True, True]) == pytest.approx(0.2)
    bins = reliability_bins([0.05, 0.95, 1.0], [False, True, True])
    assert [b["n"] for b in bins] == [1, 0, 0, 0, 0, 0, 0, 0, 0, 2]
    assert bins[9]["accuracy"] == 1.0 and bins[9]["confidence"] == pytest.approx(0.975)
    with pytest.raises(ValueError):
        expected_calibration_error([0.5], [])


def test_reliability_chart_draws_a_bar_per_filled_bin():
    import numpy as np

    from dreamplan.pictures.plots import reliability_chart

    bins = reliability_bins([0.3, 0.3, 0.95], [True, False, True])
    img = reliability_chart(bins, "test")
    empty = reliability_chart(reliability_bins([], []), "test")
    assert img.shape == empty.shape and img.dtype == np.uint8
    assert (img != empty).any()  # the bars


def test_the_verdicts_condition_end_to_end(tmp_path):
    from dreamplan.evaluation.runner import EvalConfig, run_eval
    from dreamplan.language.verdict_families import ALL_VERDICT_FAMILIES
    from dreamplan.planner.planner import default_model_dir

    cfg = EvalConfig(
        models=(str(default_model_dir()),), conditions=("template", "verdicts"), episodes=2, controller="servo"
    )
    res = run_eval(cfg, tmp_path, workers=1)
    v = res["dreamcell:verdicts"]["verdicts"]
    assert set(v["families"]) == set(ALL_VERDICT_FAMILIES)
    assert v["overall"]["commands"] == 2 * len(ALL_VERDICT_FAMILIES)
    recs = [json.loads(x) for x in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    rows = [c for r in recs if r["condition"] == "verdicts" for c in r["commands"]]
    # what should run ran, and moved only the block it was asked to move; tasks of several placements are
    # judged, not executed
    for c in rows:
        if c["sequence"]:
            assert not c["executed"] and (c["verdict"]["kind"] != "ok" or "not_executed" in c)
            continue
        assert c["executed"] == (c["verdict"]["kind"] == "ok")
        if c["executed"]:
            assert set(c["moved"]) <= {c["truth"][0]}
    assert v["overall"]["wrong_executions"]["count"] == sum(c["wrong_execution"] for c in rows)
    assert v["calibration"]["points"] >= 2 + 2  # the template episodes count too
    tpl = [r for r in recs if r["condition"] == "template"]
    assert all(r["verdict"]["kind"] == "ok" and r["verdict"]["top_correct"] for r in tpl)
    assert res["dreamcell:template"]["verdict_ok"]["count"] == 2
    md = (tmp_path / "results.md").read_text()
    assert "## Verdicts" in md and "ECE" in md
    assert (tmp_path / "reliability.png").read_bytes()[:4] == b"\x89PNG"
