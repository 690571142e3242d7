"""hrcsim report on synthetic cells: tables, tests, findings, figures, and which folders count."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from hrcsim import manifest, report, task

N = 20


def fake_cell(root, name, planner, pf, pe, rng, *, n=N, drift=None, errors=None, assigned=None):
    """A cell folder as ``hrcsim run`` writes it, with made-up episodes and belief trajectories."""
    d = root / name
    d.mkdir(parents=True)
    errors = (1 + 10 * pe) * (1.3 - pf) if errors is None else errors
    assigned = 6.0 if assigned is None else assigned
    t_end = rng.uniform(300, 600, n)
    ep = {
        "episode": np.arange(n), "p_follow": pf, "p_error": pe, "planner": planner, "seed": 0, "status": "done",
        "t_end": t_end, "makespan": t_end, "n_human_errors": rng.poisson(errors, n),
        "n_assigned_to_human": rng.poisson(assigned, n), "n_assigned_to_robot": rng.poisson(2, n),
    }
    for c in task.COLORS:
        r = rng.integers(0, 4, n)
        ep[f"n_robot_{c}"], ep[f"n_human_{c}"] = r, 5 - r
    rows = []
    for i in range(n):
        k = rng.integers(3, 9)
        ts = np.sort(np.r_[0.0, rng.uniform(0, t_end[i], k - 1)])
        rows.append(pd.DataFrame({"row": i, "decision": np.arange(k), "t": ts,
                                  "p_f": np.linspace(0.7, pf, k), "p_e": np.linspace(0.1, pe, k),
                                  "cum_assigned_to_human": np.cumsum(rng.integers(0, 2, k))}))
    files = [d / "episodes.parquet", d / "trajectories.parquet"]
    pd.DataFrame(ep).to_parquet(files[0])
    pd.concat(rows).to_parquet(files[1])
    drift = drift or {}
    cfg = {"human": {"p_follow": pf, "p_error": pe, "drift": {"at_fraction": drift.get("at"),
                                                              "p_follow": drift.get("pf"), "p_error": None}},
           "planner": {"name": planner}, "n_humans": n, "seed": 0}
    ov = [f"human.p_follow={pf}", f"human.p_error={pe}", f"planner={planner}"]
    if drift:
        ov += [f"human.drift.at_fraction={drift['at']}", f"human.drift.p_follow={drift['pf']}"]
    manifest.write(d, cfg, files, overrides=ov)
    return d


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    """The 27 paper cells; errors rise with P_error and fall with P_follow; at (0.3, 0.1) the
    non-adaptive planners assign clearly more."""
    root = tmp_path_factory.mktemp("study")
    rng = np.random.default_rng(1)
    for pf in report.PF_LEVELS:
        for pe in report.PE_LEVELS:
            for p in report.PLANNERS:
                asg = 9.0 if (pf, pe) == (0.3, 0.1) and p != "adaptive" else 6.0
                fake_cell(root, f"pf{pf}_pe{pe}_{p}", p, pf, pe, rng, assigned=asg)
    fake_cell(root, "pf0.3_pe0.1_adaptive_drift0.5-pf0.9", "adaptive", 0.3, 0.1, rng, drift={"at": 0.5, "pf": 0.9})
    return root


def test_report_writes_tables_findings_and_figures(study_dir):
    r = report.build(study_dir)
    t3 = (study_dir / "table3.md").read_text()
    assert t3.startswith("# Table III")
    row = next(line for line in t3.splitlines() if line.startswith("| 0.3 | 0.1 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert len(cells) == 2 + 2 * 3
    assert cells[3] == "1.07" and cells[5] == "1.13" and cells[7] == "1"  # the paper's Table III
    import re

    assert re.fullmatch(r"\d+\.\d\d \[-?\d+\.\d\d, \d+\.\d\d\] \(20\)[*†]*", cells[2])
    t4 = (study_dir / "table4.md").read_text()
    assert "8.93*" in t4  # the paper's significance mark
    assert r"\begin{tabular}" in (study_dir / "table4.tex").read_text()
    # the drifting human is not in the tables, but in cells.md
    assert t3.count("(20)") == 27
    assert "pf0.3_pe0.1_drift0.5-pf0.9" in (study_dir / "cells.md").read_text()

    f = (study_dir / "findings.md").read_text()
    items = [line for line in f.splitlines() if re.match(r"\d\. \*\*", line)]
    assert len(items) == 5
    assert items[0].startswith("1. **Reproduced**")  # errors rise with P_error, by construction
    assert items[1].startswith("2. **Reproduced**")  # and fall with P_follow
    assert items[2].startswith("3. **Reproduced**")  # non-adaptive assigns more at (0.3, 0.1)
    assert [ok for ok, _ in r["findings"]][:3] == [True, True, True]

    for name in ("beliefs_by_pfollow", "cumulative_assigned_by_perror", "color_split", "table_means",
                 "drift_beliefs"):
        png = study_dir / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_tests_are_the_scipy_tests(study_dir):
    report.build(study_dir, figures=False)
    t = pd.read_csv(study_dir / "table4_tests.csv")
    r = t[(t.planner == "nonadaptive_e0") & (t.p_follow == 0.3) & (t.p_error == 0.1)].iloc[0]
    a = pd.read_parquet(study_dir / "pf0.3_pe0.1_nonadaptive_e0" / "episodes.parquet").n_assigned_to_human
    b = pd.read_parquet(study_dir / "pf0.3_pe0.1_adaptive" / "episodes.parquet").n_assigned_to_human
    assert r.p_anova == pytest.approx(sps.f_oneway(a, b).pvalue)
    assert r.F == pytest.approx(sps.f_oneway(a, b).statistic)
    assert r.p_welch == pytest.approx(sps.ttest_ind(a, b, equal_var=False).pvalue)
    assert r.p_paired == pytest.approx(sps.ttest_rel(a, b).pvalue)
    assert r["diff"] == pytest.approx(a.mean() - b.mean())
    assert r.sig == (r.p_anova < 0.05)
    assert len(t) == 18 and (t.p_holm >= t.p_anova - 1e-12).all()


def test_cells_in_numbered_folders_count_and_broken_ones_do_not(tmp_path):
    rng = np.random.default_rng(0)
    fake_cell(tmp_path, "0", "adaptive", 0.3, 0.1, rng)
    fake_cell(tmp_path, "1", "nonadaptive_e0", 0.3, 0.1, rng)
    bad = fake_cell(tmp_path, "2", "adaptive", 0.9, 0.1, rng)
    with open(bad / "episodes.parquet", "ab") as f:
        f.write(b"x")
    half = tmp_path / "3"
    half.mkdir()
    pd.DataFrame({"x": [1]}).to_parquet(half / "episodes.parquet")  # killed before its manifest
    col = report.collect(tmp_path)
    assert sorted(c.name for c in col.cells) == ["0", "1"]
    assert dict(col.skipped) == {"2": "episodes.parquet size differs", "3": "no manifest"}
    r = report.build(tmp_path, figures=False)
    assert "(20)" in (tmp_path / "table3.md").read_text()
    assert "Not testable" in (tmp_path / "findings.md").read_text()
    assert r["collection"].skipped


def test_empty_folder_is_an_error(tmp_path):
    with pytest.raises(report.ReportError, match="no finished cell"):
        report.build(tmp_path)


def test_hedges_g_and_holm():
    g = report.hedges_g([1, 2, 3, 4], [2, 3, 4, 5])
    assert g == pytest.approx(-1 / np.sqrt(5 / 3) * (1 - 3 / 23))
    assert report.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert np.isnan(report.holm([np.nan, 0.5])[0])


def test_beliefs_held_between_decisions_on_normalised_time():
    traj = pd.DataFrame({"row": [0, 0, 0, 1, 1], "decision": [0, 1, 2, 0, 1], "t": [0, 50, 100, 20, 40],
                         "p_f": [0.7, 0.5, 0.3, 0.9, 0.8]})
    g = report.step_on_grid(traj, np.array([200.0, 100.0]), ["p_f"], grid=np.array([0, 0.2, 0.25, 0.5, 0.9]))
    assert g["p_f"] == pytest.approx(np.array([[0.7, 0.7, 0.5, 0.3, 0.3], [0.9, 0.9, 0.9, 0.8, 0.8]]))


def test_latex_tables_are_balanced(study_dir):
    import re

    report.build(study_dir, figures=False)
    for name in ("table3.tex", "table4.tex"):
        tex = re.sub(r"\\[{}%&_$]", "", (study_dir / name).read_text())
        tex = "\n".join(line for line in tex.splitlines() if not line.startswith("%"))
        assert tex.count("{") == tex.count("}"), name
        assert tex.count("$") % 2 == 0, name
        assert tex.count(r"\begin{tabular}") == tex.count(r"\end{tabular}") == 2
