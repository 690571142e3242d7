"""A synthetic-human population fitted to the real study (``population=study``).

Per session, the logs give empirical counterparts of the parameters of the
synthetic human (the paper's synthetic human, §VI):

* ``p_follow``: of the human's decisions taken while a robot assignment was
  pending, the fraction that were following (doing an assigned subtask).
  Human events are logged when they end, so each decision is placed one
  nominal action time before its event (not before the previous event);
  see ``decision_times``.
* ``assign_rate``: of the human's own moves (placements it chose and
  assignments it made), the fraction that were assignments to the robot;
  the paper's synthetic human (§VI) ties this to p_follow through g(p) (``ASSIGN_POLY``).
* ``p_error``: wrong placements plus wrong-color assignments per own move
  (the paper's synthetic human, §VI's error applies to own moves; removing a correct block, which the
  model has no action for, is reported separately as ``remove_rate``).
* ``speed``: an effective walking speed from the logged round-trip distances
  and the time since the human's previous event; see ``session_speed``.
* ``think_s``: the human's decision latency before an own placement: the
  median over the session's own placements (not its first event) of the time
  from the human's previous event beyond the walk at the session's speed
  (``session_think``); the real humans spent a median 21 s (dev) there, the
  paper's synthetic human none.
* ``start_delay_s``: when the human made its first decision, from the
  session's start (its first event's ``decision_times``): the participants
  took a median 138 s (dev) before their first action, which the paper's
  episode, starting with a decision at t = 0, lacks.

``sample_humans`` resamples whole sessions of a pattern (keeping the
correlation of the three parameters) with a small Gaussian jitter.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from hrcsim.userstudy.oep import oep
from hrcsim.userstudy.data import PATTERNS, StudyFrames

# The paper's synthetic human (§VI): g(p) = 0.3636 p^2 - 1.356 p + 0.9982 (the 2022 reference model).
ASSIGN_POLY = (0.3636, -1.356, 0.9982)
D_HANDLE_M = 6.0  # picking, scanning and placing as an equivalent distance (the kitting room, paper §IV-A calibration)
# Time of an assignment to the robot, from the human's previous event: the dev sessions'
# median (``assign_gap_s``); population/study.yaml sets human.assign_time_s to the same.
ASSIGN_TIME_S = 28.6
NOMINAL_SPEED = 1.2  # m/s, the planner's nominal human speed (the kitting room, paper §IV-A)
# The human's event gaps hold walking plus deciding, waiting at the red light
# and idling; the fast end of the per-event speeds approximates pure work.
SPEED_QUANTILE = 0.8
MIN_SPEED_EVENTS = 3  # fewer timed trips than this: the session's speed is unknown
JITTER_FRACTION = 0.25  # jitter sd as a fraction of the across-session sd of each parameter
SPEED_FLOOR = 0.1  # m/s; sampled speeds are clipped to at least this

OWN_PLACE = ("Human", "Return")  # self-chosen placements, correct and wrong
OWN_ASSIGN = ("Assigned_to_Robot", "Reject")  # assignments to the robot, correct and wrong color
FOLLOW = "Assigned_to_Human"
DECISIONS = OWN_PLACE + OWN_ASSIGN + (FOLLOW,)
WRONG = ("Return", "Reject")
WRONG_REMOVE = "Wrong_Return"
CANCEL = "Cancel_Assign"
# Pseudo-observations at the pattern's pooled rate added to each session's counts
# (a Beta prior): a session with few own moves gets a rate near its pattern's.
PRIOR_WEIGHT = 2.0


def assign_gap_s(frames: StudyFrames) -> float:
    """Median time from the human's previous logged event (or the session's start) to an assignment."""
    gaps = []
    for (pid, task), h in frames.human_actions.groupby(["id", "task"], sort=False):
        h = h.sort_values("seq")
        start = frames.tasks.loc[(frames.tasks["id"] == pid) & (frames.tasks["task"] == task),
                                 "t_experiment_start"].iloc[0]
        t = h["t"].to_numpy(float)
        prev = np.concatenate([[start], t[:-1]])
        gaps.extend((t - prev)[h["type"].isin(OWN_ASSIGN).to_numpy()])
    return float(np.median(gaps))


ROBOT_PLACE = ("Robot", "Assigned_to_Robot", "Human_by_Robot")  # the robot's placements
ROBOT_TABLE_BY_TRAVEL = {4.0: "RT1", 12.0: "RT2"}  # logged round trip (m) -> robot table (README §3)


def robot_action_means(frames: StudyFrames) -> dict:
    """The real robot's mean action time by robot table, and of a return, s (``robot.measured_s``).

    The simulated robot takes one fixed time per action; the mean, not the
    median, makes its summed time (the makespan) right on average.
    """
    r = frames.robot_actions
    timed = r[r["action_time"] > 0]
    place = timed[timed["type"].isin(ROBOT_PLACE)]
    out = {table: float(place.loc[place["travel_distance"] == d, "action_time"].mean())
           for d, table in ROBOT_TABLE_BY_TRAVEL.items()}
    out["return"] = float(timed.loc[timed["type"] == "Return", "action_time"].mean())
    return out


def g_assign(p_follow) -> np.ndarray:
    """The paper's synthetic human's (§VI) probability that an own move is an assignment to the robot."""
    return np.polyval(ASSIGN_POLY, np.asarray(p_follow, dtype=float))


def session_speed(t: np.ndarray, dist: np.ndarray) -> tuple[float, int]:
    """Effective speed (m/s) of one session's human and the number of trips used.

    Each physical event (distance > 0) is timed from the human's previous
    logged event; (distance + D_HANDLE_M) / gap is that trip's speed, a lower
    bound on the true one because the gap also holds deciding and waiting.
    The SPEED_QUANTILE quantile of the trip speeds keeps the fast trips.
    """
    gaps = np.diff(t)
    d = dist[1:]
    ok = (d > 0) & (gaps > 0)
    if ok.sum() < MIN_SPEED_EVENTS:
        return float("nan"), int(ok.sum())
    speeds = (d[ok] + D_HANDLE_M) / gaps[ok]
    return float(np.quantile(speeds, SPEED_QUANTILE)), int(ok.sum())


def session_think(t: np.ndarray, types: list[str], dist: np.ndarray, speed: float) -> float:
    """One session's think time, s: the median over its own placements (``OWN_PLACE``, not the first
    event) of the gap from the human's previous event less the walk ``(distance + D_HANDLE_M) / speed``,
    floored at 0. The gap holds deciding and any waiting before the walk; the simulated human's own
    placement comes no sooner than this after its previous action ended (``HumanParams.think_s``).
    NaN without a known speed or an own placement.
    """
    own = np.array([k in OWN_PLACE for k in types], dtype=bool)
    own[:1] = False  # the first event's gap is the start delay
    if not np.isfinite(speed) or not own.any():
        return float("nan")
    gap = t - np.concatenate([[np.nan], t[:-1]])
    excess = gap[own] - (dist[own] + D_HANDLE_M) / speed
    return float(max(np.median(excess), 0.0))


def decision_times(t: np.ndarray, types: list[str], dist: np.ndarray, speed: float, start: float) -> np.ndarray:
    """When each human event was decided: its log time less a nominal action time.

    Never earlier than the previous event (the human was busy until then).
    """
    v = speed if np.isfinite(speed) else NOMINAL_SPEED
    dur = np.where(dist > 0, (dist + D_HANDLE_M) / v, ASSIGN_TIME_S)
    prev = np.concatenate([[start], t[:-1]])
    return np.maximum(prev, t - dur)


def _pending_to_human(robot: pd.DataFrame, human_t: np.ndarray, human_types: list[str], at: np.ndarray) -> np.ndarray:
    """Robot assignments to the human not yet done or taken back, at each time in ``at``."""
    plus = robot.loc[robot["type"] == "Assigned_to_Human", "t_action_start"].to_numpy()
    minus_r = robot.loc[robot["type"] == "Human_by_Robot", "t_action_start"].to_numpy()
    minus_h = human_t[np.array([k == FOLLOW for k in human_types], dtype=bool)]
    count = lambda times: np.searchsorted(np.sort(times), at, side="left")  # noqa: E731 (events strictly before)
    return count(plus) - count(minus_r) - count(minus_h)


def _robot_queue(robot: pd.DataFrame, human_t: np.ndarray, human_types: list[str], at: np.ndarray) -> np.ndarray:
    """Subtasks the human assigned to the robot that the robot has not started (or rejected) yet, at ``at``.

    An assignment counts from its log time; a cancellation (``Cancel_Assign``)
    removes it; the robot takes it off when it starts it (``Assigned_to_Robot``)
    or rejects it (``Reject``).
    """
    types = np.array(human_types, dtype=object)
    plus = human_t[np.isin(types, OWN_ASSIGN)]
    cancel = human_t[types == CANCEL]
    taken = robot.loc[robot["type"].isin(("Assigned_to_Robot", "Reject")), "t_action_start"].to_numpy()
    count = lambda times: np.searchsorted(np.sort(times), at, side="left")  # noqa: E731 (events strictly before)
    return np.maximum(count(plus) - count(cancel) - count(taken), 0)


def _shrunk(k: int, n: int, prior: float) -> float:
    """(k + PRIOR_WEIGHT * prior) / (n + PRIOR_WEIGHT): a session's rate pulled toward its pattern's."""
    if not np.isfinite(prior):
        return k / n if n else float("nan")
    return (k + PRIOR_WEIGHT * prior) / (n + PRIOR_WEIGHT)


def session_rates(frames: StudyFrames) -> pd.DataFrame:
    """One row per session: counts and the empirical rates described in the module doc."""
    hum = dict(tuple(frames.human_actions.groupby(["id", "task"], sort=False)))
    rob = dict(tuple(frames.robot_actions.groupby(["id", "task"], sort=False)))
    est = dict(tuple(frames.estimates.groupby(["id", "task"], sort=False)))
    codes = dict(zip(frames.participants["id"], frames.participants["interview_code"]))
    rows = []
    for task in frames.tasks.itertuples(index=False):
        key = (task.id, task.task)
        h = hum.get(key, frames.human_actions.iloc[:0]).sort_values("seq")
        r = rob.get(key, frames.robot_actions.iloc[:0]).sort_values("seq")
        e = est.get(key, frames.estimates.iloc[:0]).sort_values("seq")
        t = h["t"].to_numpy(float)
        types = list(h["type"])
        dist = h["travel_distance"].to_numpy(float)
        speed, n_trips = session_speed(t, dist)
        decide = decision_times(t, types, dist, speed, task.t_experiment_start)
        pending = _pending_to_human(r, t, types, decide)
        queue = _robot_queue(r, t, types, decide)
        is_own = np.array([k in OWN_PLACE + OWN_ASSIGN for k in types], dtype=bool)
        is_asg = np.array([k in OWN_ASSIGN for k in types], dtype=bool)
        first = np.zeros(len(types), dtype=bool)
        if is_own.any():
            first[np.flatnonzero(is_own)[0]] = True  # the episode's first own move
        own_empty, own_queued = is_own & ~first & (queue == 0), is_own & ~first & (queue > 0)
        is_dec = np.array([k in DECISIONS for k in types], dtype=bool)
        is_follow = np.array([k == FOLLOW for k in types], dtype=bool)
        with_pending = is_dec & ((pending > 0) | is_follow)
        n_place = sum(k in OWN_PLACE for k in types)
        n_assign = sum(k in OWN_ASSIGN for k in types)
        own = n_place + n_assign
        n_wrong = sum(k in WRONG for k in types)
        n_remove = sum(k == WRONG_REMOVE for k in types)
        r_assigned = int((r["type"] == "Assigned_to_Human").sum())
        rows.append({
            "id": task.id,
            "task": task.task,
            "pattern": task.pattern,
            "interview_code": codes.get(task.id, ""),
            "robot_assigned": r_assigned,
            "human_followed": int(is_follow.sum()),
            "human_assigned": n_assign,
            "own_placements": n_place,
            "decisions_with_pending": int(with_pending.sum()),
            "follow_fraction": is_follow.sum() / r_assigned if r_assigned else np.nan,
            "p_follow": is_follow.sum() / with_pending.sum() if with_pending.any() else np.nan,
            "assign_rate": n_assign / own if own else np.nan,
            "own_first": int(first.sum()),
            "assign_first": int((is_asg & first).sum()),
            "own_empty": int(own_empty.sum()),
            "assign_empty": int((is_asg & own_empty).sum()),
            "own_queued": int(own_queued.sum()),
            "assign_queued": int((is_asg & own_queued).sum()),
            "with_pending": int(with_pending.sum()),
            "n_wrong": n_wrong,
            "own_moves": own,
            "makespan": float(task.collaboration_time),
            "human_errors": n_wrong + n_remove,
            "p_error": n_wrong / own if own else np.nan,
            "remove_rate": n_remove / own if own else np.nan,
            "speed": speed,
            "speed_trips": n_trips,
            "start_delay_s": float(decide[0] - task.t_experiment_start) if len(decide) else float("nan"),
            "think_s": session_think(t, types, dist, speed),
            "oep": oep(e["t_norm"].to_numpy(float), e["p_f"].to_numpy(float)) if len(e) > 3 else np.nan,
        })
    df = pd.DataFrame(rows)
    df["g_of_p_follow"] = g_assign(df["p_follow"])
    return df


PARAMS = ("p_follow", "p_error", "speed")
# The study human's parameters per session (docs/study.md, "The study human").
STUDY_PARAMS = ("p_follow", "p_assign_first", "p_assign_empty", "p_assign_queued", "p_error", "speed")
# parameter -> (successes, trials) columns of session_rates
COUNTS = {
    "p_follow": ("human_followed", "with_pending"),
    "p_assign_first": ("assign_first", "own_first"),
    "p_assign_empty": ("assign_empty", "own_empty"),
    "p_assign_queued": ("assign_queued", "own_queued"),
    "p_error": ("human_errors", "own_moves"),  # removing a correct block counts as an error too
}


def shift_logit(p, shift: float) -> np.ndarray:
    """p moved by ``shift`` on the logit scale (0 and 1 stay put; shift 0: p unchanged)."""
    p = np.asarray(p, dtype=float)
    if shift == 0:
        return p
    with np.errstate(divide="ignore"):
        z = np.log(p) - np.log1p(-p) + shift
    return 1.0 / (1.0 + np.exp(-z))


ASSIGN_RATES = ("p_assign_first", "p_assign_empty", "p_assign_queued")


def session_humans(rates: pd.DataFrame, assign_shift: float = 0.0, follow_shift: float = 0.0) -> pd.DataFrame:
    """Each session's study-human parameters from its counts (``session_rates`` rows).

    A rate is the session's successes over trials, pulled toward the pooled
    rate of its pattern's sessions in ``rates`` by PRIOR_WEIGHT
    pseudo-observations (a Beta prior); the speed is the session's, or its
    pattern's mean where the session has too few timed trips. Only the rows
    given are used: pass the training sessions for a held-out check.
    ``assign_shift`` / ``follow_shift`` move the assignment rates / p_follow
    on the logit scale: the calibration of docs/study.md.
    """
    out = rates[["id", "task", "pattern"]].copy()
    for name, (k_col, n_col) in COUNTS.items():
        vals = np.full(len(rates), np.nan)
        for pat, sub in rates.groupby("pattern"):
            n_tot = sub[n_col].sum()
            pooled = sub[k_col].sum() / n_tot if n_tot else float("nan")
            idx = np.flatnonzero((rates["pattern"] == pat).to_numpy())
            vals[idx] = [_shrunk(int(k), int(n), pooled) for k, n in zip(sub[k_col], sub[n_col])]
        out[name] = vals
    out["speed"] = rates["speed"].fillna(rates.groupby("pattern")["speed"].transform("mean"))
    for col in ("start_delay_s", "think_s"):  # a session without one: its pattern's mean
        out[col] = rates[col].fillna(rates.groupby("pattern")[col].transform("mean"))
    for name in ASSIGN_RATES:
        out[name] = shift_logit(out[name], assign_shift)
    out["p_follow"] = shift_logit(out["p_follow"], follow_shift)
    return out.reset_index(drop=True)


def fit_population(study_frames: StudyFrames, ids=None, assign_shift: float = 0.0, follow_shift: float = 0.0) -> dict:
    """Per pattern: the sessions' fitted humans (``session_humans``), their spread, and a check of g.

    ``ids``: participant ids to fit on (default: every session); a k-fold
    check fits on the other folds' participants only.
    """
    rates = session_rates(study_frames)
    if ids is not None:
        rates = rates[rates["id"].isin(set(ids))].reset_index(drop=True)
    humans = session_humans(rates, assign_shift, follow_shift)
    fit: dict = {"patterns": {}, "constants": {
        "d_handle_m": D_HANDLE_M, "speed_quantile": SPEED_QUANTILE, "jitter_fraction": JITTER_FRACTION,
        "assign_poly": list(ASSIGN_POLY), "prior_weight": PRIOR_WEIGHT, "assign_shift": assign_shift,
        "follow_shift": follow_shift,
    }}
    for pat in PATTERNS:
        sub = humans[humans["pattern"] == pat]
        if sub.empty:
            continue
        r = rates[rates["pattern"] == pat]
        sessions = sub[["id", "task", *STUDY_PARAMS, "start_delay_s", "think_s"]].copy()
        sessions["assign_rate"] = r["assign_rate"].to_numpy()
        sessions["follow_fraction"] = r["follow_fraction"].to_numpy()
        fit["patterns"][pat] = {
            "n_sessions": int(len(sub)),
            "sessions": sessions.to_dict(orient="list"),
            "mean": {p: float(sub[p].mean()) for p in STUDY_PARAMS},
            "sd": {p: float(sub[p].std(ddof=1)) for p in STUDY_PARAMS},
            "follow_fraction_mean": float(r["follow_fraction"].mean()),
            "assign_rate_mean": float(r["assign_rate"].mean()),
        }
    ok = rates[["p_follow", "assign_rate"]].dropna()
    resid = ok["assign_rate"] - g_assign(ok["p_follow"])
    fit["g_check"] = {
        "n_sessions": int(len(ok)),
        "corr": float(np.corrcoef(ok["p_follow"], ok["assign_rate"])[0, 1]) if len(ok) > 2 else float("nan"),
        "mean_residual": float(resid.mean()),
        "rmse": float(np.sqrt((resid**2).mean())),
        "fitted_poly": [float(c) for c in np.polyfit(ok["p_follow"], ok["assign_rate"], 2)] if len(ok) > 3 else [],
    }
    return fit


def sample_humans(fit: dict, pattern: str, n: int, seed: int) -> dict:
    """``n`` synthetic humans for ``pattern``: resampled sessions plus a small jitter.

    Returns numpy arrays p_follow, p_error, speed (and the index of the
    resampled session). Deterministic in ``seed``.
    """
    if pattern not in fit["patterns"]:
        raise KeyError(f"no fitted sessions for pattern {pattern!r}")
    if n < 0:
        raise ValueError("n must be >= 0")
    entry = fit["patterns"][pattern]
    rng = np.random.Generator(np.random.PCG64(seed))
    pick = rng.integers(0, entry["n_sessions"], size=n)
    out: dict = {"session": pick}
    frac = fit["constants"]["jitter_fraction"]
    for p in PARAMS:
        base = np.asarray(entry["sessions"][p], dtype=float)[pick]
        sd = entry["sd"][p]
        jitter = rng.normal(0.0, frac * sd if np.isfinite(sd) else 0.0, size=n)
        out[p] = base + jitter
    out["p_follow"] = np.clip(out["p_follow"], 0.0, 1.0)
    out["p_error"] = np.clip(out["p_error"], 0.0, 1.0)
    out["speed"] = np.maximum(out["speed"], SPEED_FLOOR)
    return out


SUMMARY_COLUMNS = ("robot_assigned", "human_assigned", "human_errors", "oep", "makespan")


def real_summary(study_frames: StudyFrames) -> pd.DataFrame:
    """Per pattern: mean, sd and median of the per-session counts and oep."""
    rates = session_rates(study_frames)
    rows = []
    for pat, sub in rates.groupby("pattern"):
        row = {"pattern": pat, "n_sessions": int(len(sub))}
        for col in SUMMARY_COLUMNS:
            row[f"{col}_mean"] = float(sub[col].mean())
            row[f"{col}_sd"] = float(sub[col].std(ddof=1))
            row[f"{col}_median"] = float(sub[col].median())
        rows.append(row)
    return pd.DataFrame(rows)
