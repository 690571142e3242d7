"""hrcsim report on synthetic cells, end to end: tables, tests, findings, figures, and which folders count.

The statistics have their tests in tests/test_stats.py, the report's modules theirs in tests/paper/report/."""

from __future__ import annotations

import os
import re

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from hrcsim.run import manifest
from hrcsim.paper import report
from hrcsim.model import task

N = 20


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out.get(k) or {}, v) if isinstance(v, dict) else v
    return out


def fake_cell(root, name, planner, pf, pe, rng, *, n=N, drift=None, errors=None, assigned=None, config=None,
              seed=0, traj=True, makespan=None, colors=True):
    """A cell folder as ``hrcsim run`` writes it, with made-up episodes and belief trajectories.

    ``errors`` / ``assigned``: a Poisson mean, or the episodes' values; ``config``: merged into the
    manifest's config (a nested dict, e.g. {"scenario": {"robot_time_ratio": 2.0}})."""
    d = root / name
    d.mkdir(parents=True)
    errors = (1 + 10 * pe) * (1.3 - pf) if errors is None else errors
    assigned = 6.0 if assigned is None else assigned
    t_end = rng.uniform(300, 600, n) if makespan is None else np.asarray(makespan, float)

    def draw(v):
        return np.asarray(v) if np.ndim(v) else rng.poisson(v, n)

    ep = {
        "episode": np.arange(n), "p_follow": pf, "p_error": pe, "planner": planner, "seed": seed, "status": "done",
        "t_end": t_end, "makespan": t_end, "n_human_errors": draw(errors),
        "n_assigned_to_human": draw(assigned), "n_assigned_to_robot": rng.poisson(2, n),
    }
    for c in task.COLORS if colors else ():
        r = rng.integers(0, 4, n)
        ep[f"n_robot_{c}"], ep[f"n_human_{c}"] = r, 5 - r
    rows = []
    for i in range(n):
        k = rng.integers(3, 9)
        ts = np.sort(np.r_[0.0, rng.uniform(0, t_end[i], k - 1)])
        rows.append(pd.DataFrame({"row": i, "decision": np.arange(k), "t": ts,
                                  "p_f": np.linspace(0.7, pf, k), "p_e": np.linspace(0.1, pe, k),
                                  "cum_assigned_to_human": np.cumsum(rng.integers(0, 2, k))}))
    files = [d / "episodes.parquet"] + ([d / "trajectories.parquet"] if traj else [])
    pd.DataFrame(ep).to_parquet(files[0])
    if traj:
        pd.concat(rows).to_parquet(files[1])
    drift = drift or {}
    cfg = {"human": {"p_follow": pf, "p_error": pe, "drift": {"at_fraction": drift.get("at"),
                                                              "p_follow": drift.get("pf"), "p_error": None}},
           "planner": {"name": planner}, "n_humans": n, "seed": seed}
    cfg = _merge(cfg, config or {})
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


@pytest.mark.slow
def test_report_writes_tables_findings_and_figures(study_dir):
    r = report.build(study_dir)
    t3 = (study_dir / "table3.md").read_text()
    assert t3.startswith("# Table III")
    row = next(line for line in t3.splitlines() if line.startswith("| 0.3 | 0.1 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert len(cells) == 2 + 3 * 3  # per planner: ours, the paper's, the 15-run interval
    assert cells[3] == "1.07" and cells[6] == "1.13" and cells[9] == "1"  # the paper's Table III
    import re

    assert re.fullmatch(r"\d+\.\d\d \[-?\d+\.\d\d, \d+\.\d\d\] \(20\)[*†]*", cells[2])
    assert re.fullmatch(r"\[\d+\.\d\d, \d+\.\d\d\] [✓✗]", cells[4])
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


@pytest.mark.slow
def test_figures_have_no_cut_or_overlapping_text(study_dir, tmp_path, caplog):
    """Every figure the report writes, and the color split with a long note, lay out cleanly."""
    import logging

    from hrcsim.paper.report import figures
    from hrcsim.paper.report.collect import collect

    with caplog.at_level(logging.WARNING, logger=figures.__name__):
        r = report.build(study_dir, tmp_path / "out")
        figures.fig_colors(collect(study_dir), tmp_path / "long.png", "N = 1000..1200 per cell, kitting world " * 3)
    assert len([k for k in r["written"] if k.startswith("figures/")]) == 5
    assert [rec.getMessage() for rec in caplog.records] == []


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


def test_latex_tables_are_balanced(study_dir):
    import re

    report.build(study_dir, figures=False)
    for name in ("table3.tex", "table4.tex"):
        tex = re.sub(r"\\[{}%&_$]", "", (study_dir / name).read_text())
        tex = "\n".join(line for line in tex.splitlines() if not line.startswith("%"))
        assert tex.count("{") == tex.count("}"), name
        assert tex.count("$") % 2 == 0, name
        assert tex.count(r"\begin{tabular}") == tex.count(r"\end{tabular}") == 2


# --- the paper's means against 15 of our episodes ------------------------------------------------


@pytest.fixture()
def match_dir(tmp_path):
    """Two cells at (0.3, 0.1): the 15-run interval holds the paper's adaptive errors (1.0) and
    non-adaptive assignments (8.93), and excludes the other two paper means."""
    rng = np.random.default_rng(0)
    fake_cell(tmp_path, "pf0.3_pe0.1_adaptive", "adaptive", 0.3, 0.1, rng, errors=np.tile([0, 2], 10),
              assigned=np.full(N, 6), makespan=np.arange(1, N + 1) * 10.0)
    fake_cell(tmp_path, "pf0.3_pe0.1_nonadaptive_e0", "nonadaptive_e0", 0.3, 0.1, rng, errors=np.tile([3, 4], 10),
              assigned=np.tile([8, 10], 10))
    return tmp_path


def test_paper_match_counts_the_paper_means_inside_our_15_run_interval(match_dir):
    r = report.build(match_dir, figures=False)
    m = pd.read_csv(match_dir / "paper_match.csv")
    a = m[m.planner == "adaptive"].iloc[0]
    n = m[m.planner == "nonadaptive_e0"].iloc[0]
    assert (a.errors_lo15, a.errors_hi15) == pytest.approx((8 / 15, 22 / 15))
    assert a.errors_paper == 1.0 and bool(a.errors_inside)
    assert (a.assigned_lo15, a.assigned_hi15) == (6.0, 6.0) and not a.assigned_inside  # paper 6.8
    assert n.errors_lo15 >= 3 and not n.errors_inside  # paper 1.07
    assert n.assigned_lo15 < 8.93 < n.assigned_hi15 and bool(n.assigned_inside)
    assert a.errors_median == 1.0 and a.makespan_median == 105.0
    md = (match_dir / "paper_match.md").read_text()
    assert "**2 of 4 paper means inside our 15-run 95% interval (errors 1 of 2, assigned 1 of 2); 50 of the " \
           "paper's 54 means have no cell here.**" in md
    outside = md.split("## Paper means outside")[1].split("## Every cell")[0]
    assert "| 0.3 | 0.1 | non-adaptive, α_e=0 | errors | 3.50 |" in outside
    assert "| 0.3 | 0.1 | adaptive | assigned | 6.00 | [6.00, 6.00] | 6.8 |" in outside
    assert "adaptive | errors" not in outside.replace("α_e=0 | errors", "")
    assert "seed" in md and "no makespans" in md
    t3 = (match_dir / "table3.md").read_text()
    assert "**1 of 2 paper means inside our 15-run 95% interval.**" in t3
    row = next(line for line in t3.splitlines() if line.startswith("| 0.3 | 0.1 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2].startswith("3.50 ") and cells[3] == "1.07" and re.fullmatch(r"\[3\.\d\d, 3\.\d\d\] ✗", cells[4])
    assert cells[5:] == [cells[5], "1", "[0.53, 1.47] ✓"] and cells[5].startswith("1.00 ")
    assert "2 of 4 paper means inside" in (match_dir / "findings.md").read_text()
    assert not (match_dir / "findings_by_time_ratio.md").exists()  # one group: no ratio view
    # deterministic: the same intervals on every report
    report.build(match_dir, figures=False)
    assert pd.read_csv(match_dir / "paper_match.csv").equals(m)
    assert r["groups"][""]["match"].shape[0] == 2


# --- the world and the options ---------------------------------------------------------------------


@pytest.mark.parametrize("world", ["kitting", "sim2022"])
def test_findings_and_tables_name_the_world_and_options(tmp_path, world):
    rng = np.random.default_rng(0)
    cfg = {"scenario": {"name": world, "robot_time_ratio": None},
           "human": {"policy": "sim2022" if world == "sim2022" else "spec", "cascade": False},
           "planner": {"robot_switch": "tr_pf", "startable_ties": "robot"}, "solver": {"allocation": "classes"},
           "estimator": {"error_observed_at": "selection"}, "dynamics": {"name": "event"}}
    for p in ("adaptive", "nonadaptive_e0"):
        fake_cell(tmp_path, f"pf0.3_pe0.1_{p}", p, 0.3, 0.1, rng, config=cfg)
    report.build(tmp_path, figures=False)
    f = (tmp_path / "findings.md").read_text()
    block = f.split("**World and options**")[1].split("\n\n", 2)[1]
    assert f"`{world}`" in block
    # every option that differs from the world's defaults (from the schema's configs), and only those
    differs = block.split("options that differ from the world's defaults: ")[1].split("\n")[0]
    assert "`planner.startable_ties=robot`" in differs and "`solver.allocation=classes`" in differs
    assert "`dynamics.name=event`" in block and "dynamics.name" not in differs  # said always
    for key, is_default_of_sim2022 in (("human.cascade=false", False), ("planner.robot_switch=tr_pf", True),
                                       ("estimator.error_observed_at=selection", True)):
        assert (f"`{key}`" in differs) == (world == "kitting" or not is_default_of_sim2022), (key, differs)
    assert "human.policy" not in differs  # each world's own policy
    assert "not in the manifests (" in block and "keys of the schema)" in block  # partial manifests: said so
    assert "null (the world's own robot times)" in block
    assert "this kitting scenario" not in f
    own = "the paper's own simulation world"
    room = "the user-study room"
    assert (own in f, room in f) == ((True, False) if world == "sim2022" else (False, True))
    for t in ("table3.md", "table4.md", "paper_match.md"):
        assert "**World and options**" in (tmp_path / t).read_text() and f"`{world}`" in (tmp_path / t).read_text()


# --- groups: cells that differ in more than the seed are never pooled -----------------------------


@pytest.mark.parametrize("a,b,n_b", [
    ({"scenario": {"robot_time_ratio": 1.5}}, {"scenario": {"robot_time_ratio": 3.0}}, N),
    ({"scenario": {"name": "kitting"}}, {"scenario": {"name": "sim2022"}}, N),
    ({"dynamics": {"name": "event"}}, {"dynamics": {"name": "mjx"}}, N),
    ({}, {}, 10),  # n_humans
])
@pytest.mark.slow
def test_cells_of_two_groups_are_reported_apart(tmp_path, a, b, n_b):
    rng = np.random.default_rng(0)
    for p in ("adaptive", "nonadaptive_e0"):
        fake_cell(tmp_path, f"A/pf0.3_pe0.1_{p}", p, 0.3, 0.1, rng, config=a, errors=np.ones(N))
        fake_cell(tmp_path, f"B/pf0.3_pe0.1_{p}", p, 0.3, 0.1, rng, config=b, n=n_b, errors=np.full(n_b, 5))
    col = report.collect(tmp_path)
    assert len(col.groups) == 2 and all(len(g.cells) == 2 for g in col.groups)
    assert len({report.pool_key(c) for c in col.cells}) == 4  # the same (planner, P_follow, P_error) twice
    with pytest.raises(report.ReportError, match="several groups"):
        report.table_cells(col)
    r = report.build(tmp_path, figures=False)
    means = []
    for g in col.groups:
        tcells, pooled = report.table_cells(g)
        assert not pooled and set(tcells) == {("adaptive", 0.3, 0.1), ("nonadaptive_e0", 0.3, 0.1)}
        t3 = (tmp_path / "groups" / g.slug / "table3.md").read_text()
        assert f"**Group `{g.label}`**" in t3 and "Pooled" not in t3
        row = next(line for line in t3.splitlines() if line.startswith("| 0.3 | 0.1 |"))
        cells = [c.strip() for c in row.strip("|").split("|")]
        ours = {cells[2].split(" [")[0], cells[5].split(" [")[0]}  # non-adaptive e0 and adaptive
        assert len(ours) == 1
        means.append(ours.pop())
    assert sorted(means) == ["1.00", "5.00"]  # each group's own episodes, never the pooled 3.00
    top = (tmp_path / "table3.md").read_text()
    assert all(f"groups/{g.slug}/table3.md" in top for g in col.groups)
    assert not (tmp_path / "table3.tex").exists()
    f = (tmp_path / "findings.md").read_text()
    assert f.count("## Group `") == 2 and "no table cell pools cells of two groups" in f
    assert set(pd.read_csv(tmp_path / "cells.csv").group) == {g.label for g in col.groups}
    assert len(r["groups"]) == 2


def test_cells_that_differ_only_in_the_seed_are_pooled(tmp_path):
    rng = np.random.default_rng(0)
    for s in (0, 1):
        fake_cell(tmp_path, f"pf0.3_pe0.1_adaptive_seed{s}", "adaptive", 0.3, 0.1, rng, seed=s,
                  config={"scenario": {"name": "sim2022", "robot_time_ratio": 2.0}})
    col = report.collect(tmp_path)
    assert len(col.groups) == 1
    tcells, pooled = report.table_cells(col)
    assert len(tcells[("adaptive", 0.3, 0.1)]) == 2 * N
    assert [(p.name, p.seed, p.n) for p in pooled[("adaptive", 0.3, 0.1)]] == [
        ("pf0.3_pe0.1_adaptive_seed0", 0, N), ("pf0.3_pe0.1_adaptive_seed1", 1, N)]
    report.build(tmp_path, figures=False)
    t3 = (tmp_path / "table3.md").read_text()
    assert f"({2 * N})" in t3 and "Pooled over seeds (folders whose configs differ in nothing but the seed" in t3
    assert (f"- adaptive, P_follow 0.3, P_error 0.1: N = {2 * N} = {N} (seed 0, `pf0.3_pe0.1_adaptive_seed0`) + "
            f"{N} (seed 1, `pf0.3_pe0.1_adaptive_seed1`)") in t3
    assert not (tmp_path / "groups").exists()


def test_runs_of_other_dynamics_seeds_and_n_are_never_one_cell(tmp_path):
    """One folder, one (planner, P_follow, P_error): event at seeds 0 and 1 (N 20 each), mjx at seed 0,
    event with N 10. Only the two event seeds of N 20 are pooled, and the table says how."""
    rng = np.random.default_rng(0)
    fake_cell(tmp_path, "event_s0", "adaptive", 0.3, 0.1, rng, seed=0, errors=np.ones(N),
              config={"dynamics": {"name": "event"}})
    fake_cell(tmp_path, "event_s1", "adaptive", 0.3, 0.1, rng, seed=1, errors=np.ones(N),
              config={"dynamics": {"name": "event"}})
    fake_cell(tmp_path, "mjx_s0", "adaptive", 0.3, 0.1, rng, seed=0, errors=np.full(N, 5),
              config={"dynamics": {"name": "mjx"}})
    fake_cell(tmp_path, "event_n10", "adaptive", 0.3, 0.1, rng, seed=2, n=10, errors=np.full(10, 9),
              config={"dynamics": {"name": "event"}})
    r = report.build(tmp_path, figures=False)
    col = r["collection"]
    assert sorted(len(g.cells) for g in col.groups) == [1, 1, 2]
    notes = {}
    for g in col.groups:
        tcells, pooled = report.table_cells(g)
        ep = tcells[("adaptive", 0.3, 0.1)]
        assert ep.n_human_errors.nunique() == 1  # never episodes of two runs that differ in more than the seed
        t3 = (tmp_path / "groups" / g.slug / "table3.md").read_text()
        notes[len(g.cells)] = ("Pooled over seeds" in t3, t3)
    assert not notes[1][0]
    assert notes[2][0] and f"N = {2 * N} = {N} (seed 0, `event_s0`) + {N} (seed 1, `event_s1`)" in notes[2][1]


@pytest.mark.parametrize("a,b,words", [
    ({"planner": {"fixed_p_e": 0.0}}, {"planner": {"fixed_p_e": 0.35}}, ["planner.fixed_p_e (0.0 vs 0.35)"]),
    ({"planner": {"adaptive": True}}, {"planner": {"adaptive": False}}, ["planner.adaptive (true vs false)"]),
])
def test_cells_of_one_table_cell_that_differ_in_more_than_the_seed_are_refused(tmp_path, a, b, words):
    """Keys that name the cell (the planner's own) may differ between planners, never inside one table
    cell: two such folders under one planner name are an error, not a pooled cell."""
    rng = np.random.default_rng(0)
    fake_cell(tmp_path, "x_seed0", "nonadaptive_e0", 0.3, 0.1, rng, seed=0, config=a)
    fake_cell(tmp_path, "x_seed1", "nonadaptive_e0", 0.3, 0.1, rng, seed=1, config=b)
    with pytest.raises(report.ReportError, match="may not be pooled") as err:
        report.build(tmp_path, figures=False)
    for w in ("x_seed0", "x_seed1", "(nonadaptive_e0, P_follow 0.3, P_error 0.1)", *words):
        assert w in str(err.value), str(err.value)


def test_cells_whose_manifests_record_no_config_are_never_pooled(tmp_path):
    rng = np.random.default_rng(0)
    for s in (0, 1):
        d = fake_cell(tmp_path, f"old{s}", "adaptive", 0.3, 0.1, rng, seed=s)
        m = manifest.load(d)
        m.pop("config")
        (d / manifest.NAME).write_text(__import__("json").dumps(m))
    with pytest.raises(report.ReportError, match="records no config"):
        report.build(tmp_path, figures=False)


def test_a_partial_grid_names_the_missing_cells_of_each_finding(tmp_path):
    """P_error 0.4 and P_follow 0.6 missing, and one planner: no finding can be tested."""
    rng = np.random.default_rng(0)
    for pf in (0.3, 0.9):
        for pe in (0.1, 0.8):
            fake_cell(tmp_path, f"pf{pf}_pe{pe}_adaptive", "adaptive", pf, pe, rng)
    r = report.build(tmp_path, figures=False)
    assert [ok for ok, _ in r["findings"]] == [None] * 5
    f = (tmp_path / "findings.md").read_text()
    items = [line for line in f.splitlines() if re.match(r"\d\. \*\*", line)]
    assert all(line.split(":")[0].endswith("**Not testable**") for line in items)
    assert "23 of 27 cells missing: non-adaptive, α_e=0 (0.3, 0.1)" in items[0]
    assert "adaptive (0.3, 0.4)" in items[0] and "adaptive (0.6, 0.1)" in items[0]
    assert "2 of 3 cells missing: non-adaptive, α_e=0 (0.3, 0.1), non-adaptive, α_e=0.35 (0.3, 0.1)." in items[2]
    assert "7 of 9 cells missing" in items[3] and "adaptive (0.3, 0.4)" in items[3]
    assert "7 of 9 cells missing" in items[4] and "adaptive (0.9, 0.4)" in items[4]


# --- the time-ratio view -------------------------------------------------------------------------


RATIOS = (1.0, 2.0, 4.5)


@pytest.fixture(scope="module")
def ratio_dir(tmp_path_factory):
    """The 27 paper cells in sim2022 at three time ratios; at 4.5 the errors fall with P_error."""
    root = tmp_path_factory.mktemp("ratio")
    rng = np.random.default_rng(3)
    for ratio in RATIOS:
        for pf in report.PF_LEVELS:
            for pe in report.PE_LEVELS:
                for p in report.PLANNERS:
                    pe_eff = 0.9 - pe if ratio == 4.5 else pe
                    asg = 12.0 if (pf, pe) == (0.3, 0.1) and p != "adaptive" else 6.0
                    fake_cell(root, f"pf{pf}_pe{pe}_{p}_robot_time_ratio{ratio:g}", p, pf, pe, rng, traj=False,
                              colors=False,
                              errors=(1 + 20 * pe_eff) * (1.3 - pf), assigned=asg + ratio,
                              config={"scenario": {"name": "sim2022", "robot_time_ratio": ratio},
                                      "dynamics": {"name": "event"}})
    return root


@pytest.mark.slow
def test_time_ratio_view_writes_each_finding_at_each_ratio(ratio_dir):
    r = report.build(ratio_dir)
    col = r["collection"]
    assert [g.ratio for g in col.groups] == list(RATIOS)
    assert [g.slug for g in col.groups] == ["robot_time_ratio=1", "robot_time_ratio=2", "robot_time_ratio=4.5"]
    png = ratio_dir / "figures" / "findings_by_time_ratio.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (ratio_dir / "findings_by_time_ratio.md").read_text()
    assert "| finding | ratio 1 | ratio 2 | ratio 4.5 |" in md
    rows = {line.split(" | ")[0].strip("| "): [c.strip() for c in line.strip("|").split("|")[1:]]
            for line in md.splitlines() if line.startswith("| ")}
    assert rows["1. errors rise with P_error"] == ["Reproduced", "Reproduced", "Not reproduced"]
    assert rows["3. leader, accurate (0.3, 0.1): non-adaptive assigns more"] == ["Reproduced"] * 3
    assert len([k for k in rows if re.match(r"\d\. ", k)]) == 5
    assert all(v[-1].endswith("of 54") for k, v in rows.items() if k.endswith("(total)"))
    # the panel's means: assignments rise with the ratio by construction (6 + ratio)
    asg = next(line for line in md.splitlines() if line.startswith("| assigned | adaptive | 0.3 |"))
    vals = [float(x) for x in asg.strip("|").split("|")[3:6]]
    assert vals == sorted(vals) and vals[-1] - vals[0] > 2
    for g in col.groups:  # each ratio reported on its own, none pooled
        d = ratio_dir / "groups" / g.slug
        assert (d / "table3.md").read_text().count(f"({N})") == 27
        assert "robot_time_ratio = " + g.label.split("=")[1] in (d / "findings.md").read_text()
        assert (d / "figures" / "table_means.png").exists() and not (d / "figures" / "color_split.png").exists()
    top = (ratio_dir / "findings.md").read_text()
    assert top.count("| robot_time_ratio=") == 3


def test_time_ratio_sweep_file_plans_the_27_cells_at_five_ratios():
    from pathlib import Path

    from hrcsim.paper import sweep

    f = Path(__file__).resolve().parents[2] / "sweeps" / "time_ratio.yaml"
    _, cells, varying = sweep.plan(sweep.load_spec(f), ["n_humans=2"])
    assert len(cells) == 135 and "scenario.robot_time_ratio" in varying
    assert {c.config["scenario"]["name"] for c in cells} == {"sim2022"}
    fake = [report.Cell(c.name, Path(c.name), {"config": c.config}, None, None) for c in cells]
    groups = report.group_cells(fake)
    assert [g.ratio for g in groups] == [1.0, 1.5, 2.0, 3.0, 4.5]
    assert all(len(g.cells) == 27 for g in groups)


@pytest.mark.slow
def test_the_report_folder_is_checked_and_locked_before_anything_is_written(tmp_path):
    """A file, an unwritable place and a folder a running command holds are refused with exit 2."""
    import subprocess
    import sys

    from hrcsim.app import output

    rng = np.random.default_rng(0)
    root = tmp_path / "sweep"
    fake_cell(root, "pf0.3_pe0.1_adaptive", "adaptive", 0.3, 0.1, rng)

    def report_cmd(*args):
        return subprocess.run([sys.executable, "-m", "hrcsim.cli", "report", str(root), "--no-figures", *args],
                              capture_output=True, text=True, timeout=300)

    (tmp_path / "a_file").write_text("")
    for args, words in ((["out=" + str(tmp_path / "a_file")], "is an existing file, not a folder"),
                        (["--out", "/proc/none/x"], "cannot create the folder")):
        p = report_cmd(*args)
        assert p.returncode == 2 and words in p.stderr and "Traceback" not in p.stderr, p.stderr
    output.acquire(root, "a sweep")  # as a running sweep holds its folder
    try:
        p = report_cmd()
        assert p.returncode == 2 and f"is in use by another hrcsim: pid {os.getpid()}" in p.stderr, p.stderr
        assert not (root / "table3.md").exists()
    finally:
        output.release(root)
    p = report_cmd(f"out={tmp_path / 'rep'}")  # out= as for every other command
    assert p.returncode == 0 and (tmp_path / "rep" / "table3.md").exists(), p.stderr


def test_a_sweep_off_the_paper_grid_points_to_its_summary_and_small_samples_are_flagged(tmp_path, capsys):
    from hrcsim.app import report as app_report

    rng = np.random.default_rng(0)
    for pe in (0.2, 0.5):  # not the paper's levels, 5 episodes a cell
        fake_cell(tmp_path, f"pf0.6_pe{pe}_adaptive", "adaptive", 0.6, pe, rng, n=5)
    app_report.run_report(str(tmp_path), None, False)
    out = capsys.readouterr().out
    assert "Not testable" not in out and f"planner tests: {tmp_path / 'cells.md'}" in out
    assert "none is testable on these cells" in out
    assert "Small sample: 5 episodes in the smallest cell" in out
    assert "Small sample: 5 episodes" in (tmp_path / "findings.md").read_text()
    big = tmp_path / "big"
    fake_cell(big, "pf0.3_pe0.1_adaptive", "adaptive", 0.3, 0.1, rng, n=40)
    app_report.run_report(str(big), None, False)
    out = capsys.readouterr().out
    assert "Small sample" not in out and "Small sample" not in (big / "findings.md").read_text()


def test_the_paper_mean_printed_twice_is_counted_both_ways(tmp_path):
    """Table IV's adaptive (0.9, 0.1) mean reads 9.86 in one half of the paper and 8.86 in the other."""
    rng = np.random.default_rng(0)
    fake_cell(tmp_path, "pf0.9_pe0.1_adaptive", "adaptive", 0.9, 0.1, rng,
              assigned=np.array([8.8, 8.9] * (N // 2)))
    report.build(tmp_path, figures=False)
    m = pd.read_csv(tmp_path / "paper_match.csv")
    assert m.loc[0, "assigned_paper"] == 9.86 and not m.loc[0, "assigned_inside"]
    text = (tmp_path / "paper_match.md").read_text()
    n_in = int(m.loc[0, "errors_inside"]) if not pd.isna(m.loc[0, "errors_inside"]) else 0
    assert f"{n_in + 1} of 2 reading adaptive assigned at (0.9, 0.1): 9.86 here, 8.86 in the paper's other half" in text
    assert "twice, as 9.86 and as 8.86" in (tmp_path / "table4.md").read_text()
