"""Per-episode records (docs/model.md, Outputs) from the final batched episode states.

One row per episode; column names are a stable interface for other tools
(``p_follow``, ``p_error``, ``planner``, ``seed``, ``status``, ``makespan``,
``n_human_errors``, ``n_assigned_to_human``, ``n_assigned_to_robot``, ...).
Belief trajectories go to a separate long table (one row per decision).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from hrcsim.model import estimator, task
from hrcsim.model.state import LOG_COLUMNS

AGENTS = ("human", "robot")
# Tracking lag: a belief has caught up with a changed human once its mean is within this of the
# human's current value (the definition of the lag after a change; docs/humans.md).
LAG_TOLERANCE = 0.1
TRACKED = (("p_f", "traj_pf", "traj_true_pf", "p_follow"), ("p_e", "traj_pe", "traj_true_pe", "p_error"))
# An episode still running when its batch reached the round cap (``simulate.max_rounds``): set on
# the host, after the engine's own statuses (task.STATUS_NAMES), so that no record stays "running".
STATUS_ROUND_CAP = "round_cap"
FINAL_STATUSES = (*task.STATUS_NAMES[1:], STATUS_ROUND_CAP)  # done, timeout, stuck, round_cap


def episode_frame(final, keep, table, rows, cfg, host, dyn) -> pd.DataFrame:
    """The records of the episodes ``rows`` of ``table``; ``keep`` slices the batch.

    ``dyn``: the run's dynamics backend, which reads its own measures from ``final.phys``.
    """
    n = final.n
    cells = [table.cells[c] for c in table.cell[rows]]
    status = np.asarray(final.status)[keep]
    t_end = np.asarray(final.t, float)[keep]
    t_drift = np.asarray(final.t_drift, float)[keep]
    wrong_p = np.asarray(n.wrong_placements)[keep]
    wrong_a = np.asarray(n.wrong_assignments)[keep]
    est = estimator.make_params(cfg.estimator)
    # float32 means, as the table has always had them (the planner's are float64).
    final_p_f, final_p_e = estimator.host_means(est, np.asarray(final.belief.b_f)[keep],
                                                np.asarray(final.belief.b_e)[keep], dtype=np.float32)
    measured = dyn.measures(final.phys)
    names = np.array(task.STATUS_NAMES, dtype=object)[status]
    round_cap = np.asarray(host.get("round_cap", np.zeros(len(status), bool)), bool)
    names[round_cap] = STATUS_ROUND_CAP
    d = {
        "episode": table.index[rows],
        "cell": table.cell[rows],
        "p_follow": [c.p_follow for c in cells],
        "p_error": [c.p_error for c in cells],
        "speed": [c.speed for c in cells],
        "p_assign": [np.nan if c.p_assign is None else c.p_assign for c in cells],
        # human.drift: when (fraction of spots placed correctly) and to what; NaN: no drift
        "drift_at": [np.nan if c.drift_at is None else c.drift_at for c in cells],
        "p_follow_after": [np.nan if c.p_follow_after is None else c.p_follow_after for c in cells],
        "p_error_after": [np.nan if c.p_error_after is None else c.p_error_after for c in cells],
        "drift_to": [np.nan if c.drift_to is None else c.drift_to for c in cells],
        "t_drift": np.where(np.isfinite(t_drift), t_drift, np.nan),
        "planner": [c.planner for c in cells],
        "pattern": cfg.scenario.pattern,
        "dynamics": cfg.dynamics.name,
        "seed": int(cfg.seed),
        "status": list(names),
        "makespan": np.where(status == task.DONE, t_end, np.nan),
        "t_end": t_end,
        "n_human_errors": wrong_p + wrong_a,
        "n_wrong_placements": wrong_p,
        "n_wrong_assignments": wrong_a,
        "n_assigned_to_human": np.asarray(n.assigned_to_human)[keep],
        "n_assigned_to_robot": np.asarray(n.assigned_to_robot)[keep],
        "n_followed": np.asarray(n.followed)[keep],
        "n_robot_rejects": np.asarray(n.robot_rejects)[keep],
        "n_human_rejects": np.asarray(n.human_rejects)[keep],
        "n_robot_returns": np.asarray(n.robot_returns)[keep],
        "n_human_returns": np.asarray(n.human_returns)[keep],
        "n_human_by_robot": np.asarray(n.human_by_robot)[keep],
        "n_decisions": np.asarray(n.decisions)[keep],
        "n_events": np.asarray(n.events)[keep],
        "human_idle_s": np.asarray(final.h_idle, float)[keep],
        "robot_idle_s": np.asarray(final.r_idle, float)[keep],
        "human_red_wait_s": np.asarray(final.h_red_wait, float)[keep],
        "human_travel_m": np.asarray(final.h_travel, float)[keep],
        "robot_travel_m": np.asarray(final.r_travel, float)[keep],
        # Physical measures (dynamics=mjx: every control period of the episode; NaN and 0 under event).
        **{name: col[keep] for name, col in measured._asdict().items()},
        "cache_hits": host["cache_hits"],
        "n_fallback_plans": host["fallbacks"],
        "n_wall_limited_plans": host.get("wall_limited", np.zeros(len(status), np.int64)),
        "final_p_f": final_p_f,
        "final_p_e": final_p_e,
    }
    d.update(tracking_columns(final, keep, d))
    placed = np.asarray(final.placed)[keep]
    for a, agent in enumerate(AGENTS):
        for c, color in enumerate(task.COLORS):
            d[f"n_{agent}_{color}"] = placed[:, a, c]
    human_stock = np.asarray(final.human_stock)[keep]
    robot_stock = np.asarray(final.robot_stock)[keep]
    for c, color in enumerate(task.COLORS):
        d[f"stock_human_{color}"] = human_stock[:, c]
        d[f"stock_robot_{color}"] = robot_stock[:, c]
    d["n_actions_logged"] = np.asarray(final.n_log)[keep]
    d["n_correct_spots"] = (np.asarray(final.spot_state)[keep] == task.PLACED_CORRECT).sum(axis=1)
    return pd.DataFrame(d)


def tracking_columns(final, keep, episodes: dict) -> dict:
    """Per episode and belief (p_f, p_e): the tracking error, mean |P the planner used - the human's current
    P| over its recorded decisions, and the lag after a change of that P (``human.drift``): decisions and
    seconds from the change until the first decision within ``LAG_TOLERANCE`` of the truth; censored
    (True, with the decisions and time observed since the change) if none is; NaN without a change.

    ``episodes``: the episodes' columns ``t_drift``, ``t_end`` and each P's level before and after
    (``p_follow``, ``p_follow_after``, ...; NaN after: no change)."""
    t = np.asarray(final.traj_t, float)[keep]
    t_drift, t_end = np.asarray(episodes["t_drift"], float), np.asarray(episodes["t_end"], float)
    valid = ~np.isnan(t)
    n_valid = valid.sum(axis=1)
    after = valid & (t >= np.where(np.isfinite(t_drift), t_drift, np.inf)[:, None])
    first_after = after.argmax(axis=1)
    out = {}
    for name, used, true, level in TRACKED:
        err = np.abs(np.asarray(getattr(final, used), float)[keep] - np.asarray(getattr(final, true), float)[keep])
        err = np.where(valid, err, 0.0)
        out[f"tracking_{name}"] = np.where(n_valid > 0, err.sum(axis=1) / np.maximum(n_valid, 1), np.nan)
        before, later = np.asarray(episodes[level], float), np.asarray(episodes[level + "_after"], float)
        changed = np.isfinite(t_drift) & np.isfinite(later) & (later != before)
        within = after & (err <= LAG_TOLERANCE)
        caught = within.any(axis=1)
        first_within = within.argmax(axis=1)
        t_within = np.take_along_axis(t, first_within[:, None], axis=1)[:, 0]
        out[f"lag_{name}_decisions"] = np.where(changed, np.where(caught, first_within - first_after,
                                                                  after.sum(axis=1)), np.nan)
        out[f"lag_{name}_s"] = np.where(changed, np.where(caught, t_within - t_drift, t_end - t_drift), np.nan)
        out[f"lag_{name}_censored"] = changed & ~caught
    return out


def action_frame(final, keep, rows) -> pd.DataFrame:
    """Long table of every finished action (the timeline), one row per action."""
    log = np.asarray(final.log)[keep]
    n = np.minimum(np.asarray(final.n_log)[keep], log.shape[1])
    valid = np.arange(log.shape[1])[None, :] < n[:, None]
    ep_row = np.broadcast_to(rows[:, None], valid.shape)
    d = {"row": ep_row[valid]}
    for j, c in enumerate(LOG_COLUMNS):
        d[c] = log[..., j][valid]
    df = pd.DataFrame(d)
    for c in ("agent", "act", "spot", "color"):
        df[c] = df[c].astype(np.int16)
    df["wrong"] = df["wrong"].astype(bool)
    return df


def trajectory_frame(final, keep, rows) -> pd.DataFrame:
    """Long table of the beliefs the planner used at each robot decision."""
    t = np.asarray(final.traj_t)[keep]
    valid = ~np.isnan(t)
    ep_row = np.broadcast_to(rows[:, None], t.shape)
    k = np.broadcast_to(np.arange(t.shape[1])[None, :], t.shape)
    return pd.DataFrame(
        {
            "row": ep_row[valid],
            "decision": k[valid],
            "t": t[valid],
            "p_f": np.asarray(final.traj_pf)[keep][valid],
            "p_e": np.asarray(final.traj_pe)[keep][valid],
            "cum_assigned_to_human": np.asarray(final.traj_assigned)[keep][valid],
            "true_p_f": np.asarray(final.traj_true_pf)[keep][valid],
            "true_p_e": np.asarray(final.traj_true_pe)[keep][valid],
        }
    )
