"""Per-episode tracking error and lag (``metrics.tracking_columns``) against their definitions.

Constructed trajectories, computed by hand: the error is the mean |P used - current P| over the
recorded decisions; the lag runs from the change to the first decision within LAG_TOLERANCE of the
truth, censored (with what was observed) when none is, NaN for a P that does not change.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from hrcsim.run import metrics

NAN = np.nan


def _final(t, pf, true_pf, pe=None, true_pe=None):
    t = np.asarray(t, float)
    pe = np.full_like(t, 0.2) if pe is None else np.asarray(pe, float)
    true_pe = np.full_like(t, 0.2) if true_pe is None else np.asarray(true_pe, float)
    return SimpleNamespace(traj_t=t, traj_pf=np.asarray(pf, float), traj_true_pf=np.asarray(true_pf, float),
                           traj_pe=pe, traj_true_pe=true_pe)


def _episodes(after, t_drift, t_end):
    """The episode columns ``tracking_columns`` reads: a leader (P_follow 0.3, P_error 0.2) whose
    P_follow becomes ``after`` at ``t_drift`` (None: a constant human)."""
    n = len(t_end)
    return {"t_drift": np.asarray(t_drift, float), "t_end": np.asarray(t_end, float),
            "p_follow": np.full(n, 0.3), "p_follow_after": np.full(n, NAN if after is None else after),
            "p_error": np.full(n, 0.2), "p_error_after": np.full(n, NAN)}


def test_error_and_lag_of_a_leader_who_becomes_a_follower():
    # Two episodes, 5 decision slots (NaN: not recorded); the change at t = 20 s to P_follow 0.9.
    t = [[0, 10, 20, 30, 40], [0, 10, 20, 30, NAN]]
    pf = [[0.3, 0.35, 0.5, 0.75, 0.85], [0.4, 0.4, 0.4, 0.45, NAN]]
    true = [[0.3, 0.3, 0.9, 0.9, 0.9], [0.3, 0.3, 0.9, 0.9, NAN]]
    cols = metrics.tracking_columns(_final(t, pf, true), slice(None), _episodes(0.9, [20.0, 20.0], [45.0, 35.0]))
    # episode 0: errors 0, .05, .4, .15, .05 -> mean .13; within 0.1 first at t = 40 (2 decisions after 20)
    assert cols["tracking_p_f"] == pytest.approx([0.13, (0.1 + 0.1 + 0.5 + 0.45) / 4])
    assert cols["lag_p_f_decisions"][0] == 2 and cols["lag_p_f_s"][0] == pytest.approx(20.0)
    assert not cols["lag_p_f_censored"][0]
    # episode 1 never gets within 0.1: censored, with the 2 decisions and 15 s seen since the change
    assert cols["lag_p_f_censored"][1]
    assert cols["lag_p_f_decisions"][1] == 2 and cols["lag_p_f_s"][1] == pytest.approx(15.0)
    # P_error did not change: no lag, and its tracking error is 0 here
    assert np.isnan(cols["lag_p_e_s"]).all() and not cols["lag_p_e_censored"].any()
    assert cols["tracking_p_e"] == pytest.approx([0.0, 0.0])


def test_a_constant_human_has_no_lag_and_an_episode_without_decisions_no_error():
    t = [[0, 10, NAN], [NAN, NAN, NAN]]
    pf = [[0.5, 0.6, NAN], [NAN, NAN, NAN]]
    true = [[0.3, 0.3, NAN], [NAN, NAN, NAN]]
    cols = metrics.tracking_columns(_final(t, pf, true), slice(None), _episodes(None, [NAN, NAN], [20.0, 0.0]))
    assert cols["tracking_p_f"][0] == pytest.approx(0.25) and np.isnan(cols["tracking_p_f"][1])
    assert np.isnan(cols["lag_p_f_decisions"]).all()


def test_a_belief_already_within_reach_at_the_change_has_lag_zero():
    t = [[0, 10, 20]]
    cols = metrics.tracking_columns(_final(t, [[0.3, 0.85, 0.9]], [[0.3, 0.9, 0.9]]), slice(None),
                                    _episodes(0.9, [10.0], [30.0]))
    assert cols["lag_p_f_decisions"][0] == 0 and cols["lag_p_f_s"][0] == 0.0
