"""Simulating the real study's population and comparing it with the real sessions.

``population=study`` draws synthetic humans whose following, error and
assignment rates and effective speed are resampled from the dev sessions of
each pattern (``hrcsim.userstudy.fit``), runs them with the configured
planner on that pattern, and compares per pattern the simulated and the real
distributions of: subtasks the robot assigned to the human, subtasks the
human assigned to the robot, human errors, and oep.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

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
}


def study_dir(cfg) -> str:
    return cfg.population.data or str(study_data.default_study_dir() / "dev")


def cells_for(fit: dict, pattern: str, n: int, seed: int, planner_cfg) -> list[population.Cell]:
    """n synthetic humans for one pattern, from the fitted sessions."""
    h = study_population.sample_humans(fit, pattern, n, seed)
    sessions = fit["patterns"][pattern]["sessions"]
    assign = np.asarray(sessions["assign_rate"], float)[h["session"]]
    fallback = fit["patterns"][pattern]["assign_rate_mean"]
    assign = np.where(np.isfinite(assign), assign, fallback)
    return [
        population.Cell(
            p_follow=float(h["p_follow"][i]),
            p_error=float(h["p_error"][i]),
            planner=str(planner_cfg.name),
            adaptive=bool(planner_cfg.adaptive),
            fixed_p_f=float(planner_cfg.fixed_p_f),
            fixed_p_e=float(planner_cfg.fixed_p_e),
            speed=float(h["speed"][i]),
            p_assign=float(assign[i]),
        )
        for i in range(n)
    ]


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


def run(cfg, planner_cfg, progress=None):
    """Simulate every pattern of ``population.patterns``; (episodes, trajectories, comparison)."""
    frames = study_data.load_study(study_dir(cfg))
    fit = study_population.fit_population(frames)
    eps, trs = [], []
    offset = 0
    for k, pattern in enumerate(cfg.population.patterns):
        pcfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, pattern=pattern))
        cells = cells_for(fit, pattern, int(cfg.n_humans), int(cfg.seed) + k, planner_cfg)
        table = population.individuals(cells)
        r = simulate.simulate(pcfg, cells, progress=progress, table=table)
        e = r.episodes.copy()
        e["row"] = np.arange(len(e)) + offset
        t = r.trajectories.copy()
        t["row"] = t["row"] + offset
        offset += len(e)
        eps.append(e)
        trs.append(t)
    episodes = pd.concat(eps, ignore_index=True)
    traj = pd.concat(trs, ignore_index=True)
    episodes["oep"] = episode_oep(episodes, traj, float(cfg.estimator.prior_f))
    return episodes, traj, compare(episodes, study_population.real_summary(frames))


def compare(episodes: pd.DataFrame, real: pd.DataFrame) -> pd.DataFrame:
    """Per pattern and compared metric: mean, sd and median of the simulated episodes and of the real sessions."""
    rows = []
    for pattern, g in episodes.groupby("pattern"):
        r = real[real.pattern == pattern].iloc[0]
        for sim_col, real_col in COMPARED.items():
            d = stats.describe(g[sim_col])
            rows.append({
                "pattern": pattern,
                "metric": sim_col,
                "sim_mean": d["mean"],
                "sim_sd": d["sd"],
                "sim_median": d["median"],
                "real_mean": float(r[f"{real_col}_mean"]),
                "real_sd": float(r[f"{real_col}_sd"]),
                "real_median": float(r[f"{real_col}_median"]),
                "n_sim": int(d["n"]),
                "n_real": int(r["n_sessions"]),
            })
    return pd.DataFrame(rows)


def markdown(cmp: pd.DataFrame) -> str:
    """The comparison as a Markdown table, simulated beside real."""
    return tables.markdown(pd.DataFrame({
        "pattern": list(cmp.pattern),
        "metric": list(cmp.metric),
        "simulated mean (sd)": [f"{m:.2f} ({s:.2f})" for m, s in zip(cmp.sim_mean, cmp.sim_sd)],
        "real mean (sd)": [f"{m:.2f} ({s:.2f})" for m, s in zip(cmp.real_mean, cmp.real_sd)],
        "simulated median": [f"{m:.2f}" for m in cmp.sim_median],
        "real median": [f"{m:.2f}" for m in cmp.real_median],
    }))
