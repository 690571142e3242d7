"""estimator.pending_check: whose view of the pending assignments makes a human action a following observation.

``action``: the assignments pending when the human chooses; ``robot``: those the robot saw pending to
the human at its last decision or assignment (the 2022 robot's copy of its list), and those to the
robot now. Checked on constructed states; the engine's twin checks the refresh in whole episodes.
"""

from __future__ import annotations

from types import SimpleNamespace

import jax.numpy as jnp
import pytest

from conftest import compose_cfg
from hrcsim.model import task
from hrcsim.run import simulate


@pytest.fixture(scope="module")
def engines():
    out = {}
    for rule in ("action", "robot"):
        cfg = compose_cfg("scenario=sim2022", "dynamics=event", f"estimator.pending_check={rule}")
        out[rule] = simulate.build(cfg)[1]
    return out


def _state(assigned_to_human: bool, robot_saw: bool, to_robot: bool = False):
    spot_state = jnp.full(task.N_SPOTS, task.INITIAL, jnp.int32)
    if assigned_to_human:
        spot_state = spot_state.at[3].set(task.ASSIGNED_HUMAN)
    if to_robot:
        spot_state = spot_state.at[7].set(task.ASSIGNED_ROBOT_CORRECT)
    return SimpleNamespace(spot_state=spot_state, spot_block=jnp.full(task.N_SPOTS, -1, jnp.int32),
                           r_seen_pending=jnp.bool_(robot_saw))


@pytest.mark.parametrize("now, saw, seen_action, seen_robot", [
    (True, False, True, False),   # assigned after the robot's last look: only the action rule counts it
    (False, True, False, True),   # the human took it since: only the robot's stale view counts it
    (True, True, True, True),
    (False, False, False, False),
])
def test_an_own_move_counts_by_the_rule_s_view_of_pending_assignments(engines, now, saw, seen_action, seen_robot):
    s = _state(now, saw)
    for rule, want in (("action", seen_action), ("robot", seen_robot)):
        cls, seen = engines[rule].follow_observation(s, jnp.int32(task.H_DO), jnp.bool_(False), jnp.bool_(True),
                                                     jnp.bool_(True))
        assert int(cls) == task.F_OTHER
        assert bool(seen) == want, rule


def test_an_assignment_to_the_robot_now_counts_under_both_rules(engines):
    s = _state(False, False, to_robot=True)
    for rule in ("action", "robot"):
        assert bool(engines[rule]._pending_assignments(s)), rule


def test_the_robot_s_view_leaves_out_the_spot_the_human_has_in_hand(engines):
    eng = engines["robot"]
    s = _state(True, False)
    assert bool(eng._pending_to_human(s.spot_state, s.spot_block))
    assert not bool(eng._pending_to_human(s.spot_state, s.spot_block, jnp.int32(3)))
    assert bool(eng._pending_to_human(s.spot_state, s.spot_block, jnp.int32(4)))


def test_sim2022_takes_the_2022_robot_s_rule_and_kitting_the_action_s():
    assert compose_cfg("scenario=sim2022").estimator.pending_check == "robot"
    assert compose_cfg("scenario=kitting").estimator.pending_check == "action"
