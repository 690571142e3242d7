"""hrcsim.paper.code2022 and the report's code2022.md: hrcsim's cells against the 2022 code's own runs."""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest

from hrcsim.paper import code2022
from hrcsim.paper.report.agreement import agreement_all, agreement_markdown, band_sentence

GRID = [(pf, pe) for pf in (0.3, 0.6, 0.9) for pe in (0.1, 0.4, 0.8)]


def _run(rows, label="r") -> code2022.Run:
    return code2022.Run(label, pd.DataFrame(rows), {"commit": "0" * 40, "options": {"solve_clock": "wall"}})


def _eps(planner, pf, pe, errors, assigned, status="done"):
    return [{"planner": planner, "p_follow": pf, "p_error": pe, "seed": i, "status": status,
             "n_human_errors": e, "n_assigned_to_human": a} for i, (e, a) in enumerate(zip(errors, assigned))]


def _ours(errors, assigned):
    return pd.DataFrame({"n_human_errors": errors, "n_assigned_to_human": assigned})


def test_agreement_is_the_difference_within_the_combined_interval():
    rng = np.random.default_rng(1)
    e2022, a2022 = rng.poisson(3.0, 20), rng.poisson(9.0, 20)
    run = _run(_eps("adaptive", 0.3, 0.8, e2022, a2022) + _eps("adaptive", 0.3, 0.8, [40], [0], status="crash"))
    near = _ours(rng.poisson(3.0, 400), rng.poisson(9.0, 400))
    far = _ours(rng.poisson(3.0, 400) + 5, rng.poisson(9.0, 400))
    for ours, errors_agree in ((near, True), (far, False)):
        a = code2022.agreement({("adaptive", 0.3, 0.8): ours}, run, "reference_pe").set_index("metric")
        r = a.loc["n_human_errors"]
        assert r.n_2022 == 20 and r.not_finished_2022 == 1  # the crashed episode is counted apart, not used
        assert r.mean_2022 == pytest.approx(e2022.mean())
        se = math.hypot(np.std(ours.n_human_errors, ddof=1) / math.sqrt(400), np.std(e2022, ddof=1) / math.sqrt(20))
        assert r.half_width == pytest.approx(1.959964 * se, rel=1e-5)
        assert bool(r.agree) is errors_agree
    assert code2022.counts(a) == {"adaptive": (1, 2)}  # far: the assignments agree, the errors do not


def test_which_2022_variant_a_planner_meets_follows_fixed_allocation():
    rows = []
    for v, level in (("adaptive", 1), ("nonadaptive_e0", 2), ("nonadaptive_e035", 3)):
        rows += _eps(v, 0.6, 0.4, [level] * 10, [level] * 10)
    run = _run(rows)
    cells = {(p, 0.6, 0.4): _ours([1] * 5, [1] * 5) for p in ("adaptive", "nonadaptive_e0", "nonadaptive_e035")}
    seen = {}
    for fixed in ("reference_pe", "reference", "spec"):
        a = code2022.agreement(cells, run, fixed)
        seen[fixed] = dict(zip(a.planner, a.mean_2022))
    assert seen["reference_pe"] == {"adaptive": 1, "nonadaptive_e0": 2, "nonadaptive_e035": 3}
    assert seen["reference"] == {"adaptive": 1, "nonadaptive_e0": 2, "nonadaptive_e035": 2}  # the block at p_e 0
    assert seen["spec"] == {"adaptive": 1}


def test_the_committed_runs_are_whole_and_name_their_commit():
    runs = code2022.runs()
    assert runs, "no 2022 run under hrcsim/data/ref2022"
    for r in runs:
        assert re.fullmatch(r"[0-9a-f]{40}", r.meta["commit"]), r.label
        e = r.episodes
        assert set(e.status) <= {"done", "crash", "timeout"}, r.label
        assert not e.duplicated(["planner", "p_follow", "p_error", "seed"]).any(), r.label
        for pf, pe in GRID:
            done = e[(e.planner == "adaptive") & np.isclose(e.p_follow, pf) & np.isclose(e.p_error, pe)
                     & (e.status == "done")]
            assert len(done) >= 5, (r.label, pf, pe)
        assert e.loc[e.status == "done", "makespan"].gt(0).all(), r.label


def test_the_report_page_counts_agreeing_means_and_lists_the_ones_that_do_not():
    run = code2022.runs()[0]
    done = run.episodes[run.episodes.status == "done"]
    cells = {}
    for pf, pe in GRID:
        d = done[(done.planner == "adaptive") & np.isclose(done.p_follow, pf) & np.isclose(done.p_error, pe)]
        shift = 6 if (pf, pe) == (0.3, 0.8) else 0  # one cell far off in its errors
        cells[("adaptive", pf, pe)] = _ours(np.tile(d.n_human_errors.to_numpy(), 10) + shift,
                                           np.tile(d.n_assigned_to_human.to_numpy(), 10))
    agree, runs = agreement_all(cells, "reference_pe", runs=[run])
    assert code2022.counts(agree) == {"adaptive": (17, 18)}
    assert "adaptive 17 of 18 cell means (1 run)" in band_sentence(agree)
    md = agreement_markdown(agree, runs, "reference_pe", "head", [])
    bad = md.split("## Cell means that do not agree")[1].split("## Every cell")[0]
    assert "| 0.3 | 0.8 | errors |" in bad and bad.count("✗") == 1


@pytest.mark.parametrize("config, page", [
    ({"scenario": {"name": "sim2022", "robot_time_ratio": None}}, True),
    ({"scenario": {"name": "sim2022", "robot_time_ratio": 2.0}}, False),  # robot times no longer the 2022 world's
    ({"scenario": {"name": "kitting", "robot_time_ratio": None}}, False),
])
def test_a_report_compares_with_the_2022_code_only_in_the_2022_world_as_it_is(tmp_path, config, page):
    from hrcsim.paper import report
    from tests.paper.test_report import fake_cell

    rng = np.random.default_rng(0)
    for pf, pe in GRID:
        fake_cell(tmp_path, f"pf{pf:g}_pe{pe:g}_adaptive", "adaptive", pf, pe, rng, config=config)
    report.build(tmp_path, figures=False)
    assert (tmp_path / "code2022.md").exists() is page
    assert ("Agreement with the 2022 code's own runs" in (tmp_path / "findings.md").read_text()) is page
