"""Simulating the real study's population and comparing it with the real sessions.

``population=study`` simulates, per pattern, each real session's fitted
study human (``hrcsim.userstudy.fit.session_humans``: following, three
assignment rates, error rate, speed) in turn with the configured planner, and
compares per pattern the simulated and the real distributions of: subtasks
the robot assigned to the human, subtasks the human assigned to the robot,
human errors, oep and makespan (the real mean's 95% CI; a KS test for the
two assignment counts). docs/study.md has the model, the fit and the result.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
from scipy import stats as scipy_stats

from hrcsim import stats, tables
from hrcsim.userstudy import oep as oep_mod
from hrcsim.run import population, simulate
from hrcsim.userstudy import data as study_data, fit as study_population

# simulated column -> real summary column of study_population.real_summary
COMPARED = {
    "n_assigned_to_human": "robot_assigned",
    "n_assigned_to_robot": "human_assigned",
    "n_human_errors": "human_errors",
    "oep": "oep",
    "makespan": "makespan",
}
KS_TESTED = ("n_assigned_to_human", "n_assigned_to_robot")  # the counts also compared by a two-sample KS test
COUNTS = ("n_assigned_to_human", "n_assigned_to_robot", "n_human_errors")  # per-session counts: stats.count_mean_ci
KS_ALPHA = 0.05


def study_dir(cfg) -> str:
    return cfg.population.data or str(study_data.default_study_dir() / "dev")


def cells_for(fit: dict, pattern: str, n: int, planner_cfg, start_delay: bool = False,
              think_time: bool = False) -> list[population.Cell]:
    """n synthetic humans for one pattern: the pattern's fitted sessions in turn (episode i: session i mod S).

    Each real session's fitted human (``study_population.session_humans``) is
    simulated n / S times, so the simulated sample weighs every session
    alike, as the real sample does. The episodes' PRNG streams come from the run's seed.
    ``start_delay``: each human's first decision comes at its session's ``start_delay_s``.
    ``think_time``: each human thinks its session's ``think_s`` before an own placement.
    """
    sessions = fit["patterns"][pattern]["sessions"]
    n_s = fit["patterns"][pattern]["n_sessions"]
    col = {p: np.asarray(sessions[p], float) for p in (*study_population.STUDY_PARAMS, "start_delay_s", "think_s")}
    cells = []
    for i in range(n):
        j = i % n_s
        cells.append(population.Cell(
            p_follow=float(np.clip(col["p_follow"][j], 0.0, 1.0)),
            p_error=float(np.clip(col["p_error"][j], 0.0, 1.0)),
            planner=str(planner_cfg.name),
            adaptive=bool(planner_cfg.adaptive),
            fixed_p_f=float(planner_cfg.fixed_p_f),
            fixed_p_e=float(planner_cfg.fixed_p_e),
            speed=float(max(col["speed"][j], study_population.SPEED_FLOOR)),
            p_assign_first=float(col["p_assign_first"][j]),
            p_assign=float(col["p_assign_empty"][j]),
            p_assign_queued=float(col["p_assign_queued"][j]),
            start_s=float(max(col["start_delay_s"][j], 0.0)) if start_delay else 0.0,
            think_s=float(max(col["think_s"][j], 0.0)) if think_time else 0.0,
        ))
    return cells


def episode_oep(episodes: pd.DataFrame, traj: pd.DataFrame, prior_p_f: float) -> np.ndarray:
    """oep of each episode from its belief trajectory (prior at t=0, decisions, end)."""
    out = np.full(len(episodes), np.nan)
    by_row = dict(tuple(traj.groupby("row")))
    for k, (row, ep) in enumerate(zip(episodes["row"], episodes.itertuples())):
        tr = by_row.get(row)
        if tr is None or not np.isfinite(ep.t_end) or ep.t_end <= 0:
            continue
        t = np.concatenate([[0.0], tr["t"].to_numpy(float), [ep.t_end]]) / ep.t_end
        p = np.concatenate([[prior_p_f], tr["p_f"].to_numpy(float), [ep.final_p_f]])
        if len(t) > oep_mod.OEP_DEGREE:
            out[k] = oep_mod.oep(t, p)
    return out


def run(cfg, planner_cfg, progress=None, fit_ids=None, check_ids=None, frames=None, rates=None):
    """Simulate every pattern of ``population.patterns``; (episodes, trajectories, actions, comparison).

    ``fit_ids`` / ``check_ids``: participant ids the humans are fitted on and
    the real sessions compared with (default: every dev session, both); a
    held-out fold fits on the others and checks on its own. ``frames`` / ``rates``: the study's
    logs and ``session_rates`` when the caller has them already (read from ``study_dir`` if not).
    """
    if frames is None:
        frames = study_data.load_study(study_dir(cfg))
    pop = cfg.population
    fit = study_population.fit_population(frames, ids=fit_ids, assign_shift=float(pop.assign_logit_shift),
                                          follow_shift=float(pop.follow_logit_shift))
    eps, trs, acts = [], [], []
    offset = 0
    for pattern in cfg.population.patterns:
        pcfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, pattern=pattern))
        cells = cells_for(fit, pattern, int(cfg.n_humans), planner_cfg, bool(pop.start_delay),
                          bool(pop.think_time))
        table = population.individuals(cells)
        r = simulate.simulate(pcfg, cells, progress=progress, table=table)
        e = r.episodes.copy()
        e["row"] = np.arange(len(e)) + offset
        trs.append(r.trajectories.assign(row=r.trajectories["row"] + offset))
        acts.append(r.actions.assign(row=r.actions["row"] + offset))
        offset += len(e)
        eps.append(e)
    episodes = pd.concat(eps, ignore_index=True)
    traj = pd.concat(trs, ignore_index=True)
    actions = pd.concat(acts, ignore_index=True)
    episodes["oep"] = episode_oep(episodes, traj, float(cfg.estimator.prior_f))
    if rates is None:
        rates = study_population.session_rates(frames)
    if check_ids is not None:
        rates = rates[rates["id"].isin(set(check_ids))]
    return episodes, traj, actions, compare(episodes, rates)


SHIFT_GRID = (0.0, 0.5, 1.0, 1.5)  # assign_logit_shift values tried by ``calibrate_shift``


def calibration_score(cmp: pd.DataFrame) -> tuple[int, float]:
    """How well a comparison fits: passing checks, then minus the summed |simulated - real| mean
    distance in real sds over the counts and oep (higher is better)."""
    d = (cmp.sim_mean - cmp.real_mean).abs() / cmp.real_sd
    return int(cmp.passes.sum()), -float(d[cmp.metric != "makespan"].sum())


def calibrate_shift(cfg, planner_cfg, fit_ids=None, shifts=SHIFT_GRID, frames=None, rates=None
                    ) -> tuple[float, dict]:
    """The ``population.assign_logit_shift`` of ``shifts`` whose simulated humans, fitted on
    ``fit_ids``, best match the same sessions (``calibration_score``); and every shift's score.

    A held-out check calibrates on its training sessions only, so the shift does not leak the
    held-out fold (docs/study.md).
    """
    scores = {}
    for shift in shifts:
        c = dataclasses.replace(cfg, population=dataclasses.replace(cfg.population, assign_logit_shift=float(shift)))
        *_, cmp = run(c, planner_cfg, fit_ids=fit_ids, check_ids=fit_ids, frames=frames, rates=rates)
        scores[float(shift)] = calibration_score(cmp)
    best = max(scores, key=lambda k: scores[k])
    return best, scores


def held_out(cfg, planner_cfg, k: int, shifts=SHIFT_GRID, progress=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The comparison on k held-out folds of the participants, one after the other; (comparison,
    the folds' simulated episodes with their ``fold``).

    Participants sorted by id, fold = index mod k. For each fold the humans are fitted, and the
    assignment shift calibrated (``calibrate_shift`` over ``shifts``), on the other folds'
    sessions only; the fold's own sessions are the real sample. Rows as ``compare``, with the
    fold and its chosen shift, and the same check made with the training sessions' real values in
    place of the simulated humans (``train_mean``, ``train_passes``): what a model that is the
    training data itself would score, so a check that fails there too fails on the folds'
    differences, not on the model.
    """
    frames = study_data.load_study(study_dir(cfg))
    rates = study_population.session_rates(frames)
    ids = np.array(sorted(set(frames.tasks["id"])))
    folds = np.arange(len(ids)) % k
    out, eps = [], []
    for f in range(k):
        train, test = ids[folds != f], ids[folds == f]
        shift, _ = calibrate_shift(cfg, planner_cfg, fit_ids=train, shifts=shifts, frames=frames, rates=rates)
        c = dataclasses.replace(cfg, population=dataclasses.replace(cfg.population, assign_logit_shift=shift))
        ep, _, _, cmp = run(c, planner_cfg, progress=progress, fit_ids=train, check_ids=test, frames=frames,
                         rates=rates)
        eps.append(ep.assign(fold=f))
        as_model = rates[rates["id"].isin(set(train))].rename(columns={v: m for m, v in COMPARED.items()})
        ceiling = compare(as_model[as_model["pattern"].isin(set(cmp.pattern))], rates[rates["id"].isin(set(test))])
        cmp = cmp.merge(ceiling[["pattern", "metric", "sim_mean", "passes"]].rename(
            columns={"sim_mean": "train_mean", "passes": "train_passes"}), on=["pattern", "metric"], how="left")
        out.append(cmp.assign(fold=f, shift=shift))
    return pd.concat(out, ignore_index=True), pd.concat(eps, ignore_index=True)


def compare(episodes: pd.DataFrame, real: pd.DataFrame) -> pd.DataFrame:
    """Per pattern and compared metric: simulated and real mean, sd, median; the real mean's 95% t
    interval (for the COUNTS ``stats.count_mean_ci``: clipped at 0, and the exact Poisson bound for
    a sample without a single event) and whether the simulated mean is inside it; a two-sample KS
    test (simulated vs real) for the counts in KS_TESTED.

    ``real``: one row per real session (``study_population.session_rates``).
    """
    rows = []
    for pattern, g in episodes.groupby("pattern"):
        r = real[real["pattern"] == pattern]
        for sim_col, real_col in COMPARED.items():
            d = stats.describe(g[sim_col])
            rd = stats.describe(r[real_col])
            _, lo, hi, _ = (stats.count_mean_ci if sim_col in COUNTS else stats.mean_ci)(r[real_col])
            inside = bool(lo <= d["mean"] <= hi) if np.isfinite(lo) else False
            ks_p = np.nan
            if sim_col in KS_TESTED:
                ks_p = float(scipy_stats.ks_2samp(g[sim_col].dropna(), r[real_col].dropna()).pvalue)
            rows.append({
                "pattern": pattern,
                "metric": sim_col,
                "sim_mean": d["mean"],
                "sim_sd": d["sd"],
                "sim_median": d["median"],
                "real_mean": rd["mean"],
                "real_sd": rd["sd"],
                "real_median": rd["median"],
                "real_ci_lo": lo,
                "real_ci_hi": hi,
                "inside_ci": inside,
                "ks_p": ks_p,
                "passes": inside and (not np.isfinite(ks_p) or ks_p > KS_ALPHA),
                "n_sim": int(d["n"]),
                "n_real": int(rd["n"]),
            })
    return pd.DataFrame(rows)


def failures(cmp: pd.DataFrame) -> list[str]:
    """'pattern metric (why)' for every compared statistic that fails its check."""
    out = []
    for r in cmp.itertuples():
        why = []
        if not r.inside_ci:
            why.append(f"simulated mean {r.sim_mean:.2f} outside [{r.real_ci_lo:.2f}, {r.real_ci_hi:.2f}]")
        if np.isfinite(r.ks_p) and r.ks_p <= KS_ALPHA:
            why.append(f"KS p = {r.ks_p:.3f}")
        if why:
            fold = f"fold {r.fold} " if hasattr(r, "fold") else ""
            out.append(f"{fold}{r.pattern} {r.metric} ({'; '.join(why)})")
    return out


def markdown(cmp: pd.DataFrame) -> str:
    """The comparison as a Markdown table: simulated mean, real mean with its 95% CI, KS p, verdict
    (held-out rows: their fold and shift first)."""
    lead = {"fold": list(cmp.fold), "shift": list(cmp["shift"])} if "fold" in cmp else {}
    tail = {"training sessions as the model": [f"{m:.2f} {'pass' if p else 'FAIL'}" for m, p in
                                               zip(cmp.train_mean, cmp.train_passes)]} if "train_mean" in cmp else {}
    return tables.markdown(pd.DataFrame(lead | {
        "pattern": list(cmp.pattern),
        "metric": list(cmp.metric),
        "simulated mean (sd)": [f"{m:.2f} ({s:.2f})" for m, s in zip(cmp.sim_mean, cmp.sim_sd)],
        "real mean (sd)": [f"{m:.2f} ({s:.2f})" for m, s in zip(cmp.real_mean, cmp.real_sd)],
        "real 95% CI": [f"[{lo:.2f}, {hi:.2f}]" for lo, hi in zip(cmp.real_ci_lo, cmp.real_ci_hi)],
        "inside": ["yes" if x else "NO" for x in cmp.inside_ci],
        "KS p": ["—" if not np.isfinite(p) else f"{p:.3f}" for p in cmp.ks_p],
        "N sim / real": [f"{a} / {b}" for a, b in zip(cmp.n_sim, cmp.n_real)],
        "check": ["pass" if x else "FAIL" for x in cmp.passes],
    } | tail))
