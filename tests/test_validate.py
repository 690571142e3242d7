"""Config validation: every bad value is refused with its key, good ones pass."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import compose_cfg
from hrcsim.planning import planner
from hrcsim.model import task
from hrcsim import validate

BASE = compose_cfg()

PROB_KEYS = [
    ("human", "p_follow"), ("human", "p_error"), ("human", "p_reject"), ("human", "p_self_correct"),
    ("planner", "fixed_p_f"), ("planner", "fixed_p_e"), ("estimator", "prior_f"), ("estimator", "prior_e"),
]
POSITIVE_KEYS = [("human", "speed"), ("solver", "time_limit_s"), ("episode", "timeout_s"), ("planner", "assumed_human_speed")]


def _with(cfg, section, key, value):
    sec = dataclasses.replace(getattr(cfg, section), **{key: value})
    return dataclasses.replace(cfg, **{section: sec})


def test_defaults_are_valid():
    validate.check(BASE)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    which=st.sampled_from(PROB_KEYS),
    value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5)),
)
def test_probabilities(which, value):
    section, key = which
    cfg = _with(BASE, section, key, value)
    ok = isinstance(value, (int, float)) and not (isinstance(value, float) and math.isnan(value)) and 0 <= value <= 1
    if ok:
        validate.check(cfg)
    else:
        with pytest.raises(validate.ConfigError) as e:
            validate.check(cfg)
        assert f"{section}.{key}=" in str(e.value) and "[0, 1]" in str(e.value)


@settings(max_examples=100, deadline=None)
@given(which=st.sampled_from(POSITIVE_KEYS), value=st.floats(allow_nan=True, allow_infinity=True))
def test_positive_numbers(which, value):
    section, key = which
    cfg = _with(BASE, section, key, value)
    if math.isfinite(value) and value > 0:
        # a positive value passes its key; only the rule that one action must fit the episode may refuse it
        assert all("no episode could finish" in m for m in validate.problems(cfg)), validate.problems(cfg)
    else:
        with pytest.raises(validate.ConfigError, match=f"{section}.{key}="):
            validate.check(cfg)


@pytest.mark.parametrize(
    "section,key,value,words",
    [
        ("estimator", "grid_f", 1, ">= 2"),
        ("estimator", "grid_e", 0, ">= 2"),
        ("scenario", "pattern", "Z", "allowed"),
        ("robot", "durations", "fast", "nominal"),
        ("planner", "name", "random", "adaptive"),
        ("dynamics", "name", "warp", "event"),
        ("dynamics", "kinematics", "exact", "room"),
    ],
)
def test_named_refusals(section, key, value, words):
    with pytest.raises(validate.ConfigError) as e:
        validate.check(_with(BASE, section, key, value))
    assert f"{section}.{key}=" in str(e.value) and words in str(e.value)


def test_mjx_steps_room_kinematics_only():
    cfg = _with(_with(BASE, "dynamics", "name", "mjx"), "dynamics", "kinematics", "nominal")
    with pytest.raises(validate.ConfigError, match="dynamics.kinematics='nominal': allowed with dynamics=mjx"):
        validate.check(cfg)
    validate.check(_with(BASE, "dynamics", "kinematics", "nominal"))  # event may run either


def test_run_size_and_stocks():
    with pytest.raises(validate.ConfigError, match="n_humans=0"):
        validate.check(dataclasses.replace(BASE, n_humans=0))
    cfg = _with(_with(BASE, "scenario", "human_stock", 2), "scenario", "robot_stock", 2)
    with pytest.raises(validate.ConfigError, match="cannot be completed"):
        validate.check(cfg)


def test_every_error_is_reported_at_once():
    cfg = _with(_with(BASE, "human", "p_follow", 2.0), "human", "speed", -1.0)
    with pytest.raises(validate.ConfigError) as e:
        validate.check(cfg)
    assert "human.p_follow=" in str(e.value) and "human.speed=" in str(e.value)


# Random decision instances: whatever the state, the planner returns a valid plan.
T_H = np.array([10.8, 10.8, 19.2, 19.2] * 5)
T_R = np.array([55.0, 75.0, 55.0, 75.0] * 5)
SOLVER = BASE.solver


@settings(max_examples=60, deadline=None)
@given(
    states=st.lists(st.integers(0, 5), min_size=task.N_SPOTS, max_size=task.N_SPOTS),
    busy=st.integers(-1, task.N_SPOTS - 1),
    remaining=st.floats(0, 100),
    p=st.tuples(st.floats(0, 1), st.floats(0, 1)),
    robot_can=st.lists(st.booleans(), min_size=task.N_SPOTS, max_size=task.N_SPOTS),
    human_can=st.lists(st.booleans(), min_size=task.N_SPOTS, max_size=task.N_SPOTS),
)
def test_planner_never_crashes_and_acts_validly(states, busy, remaining, p, robot_can, human_can):
    state = np.asarray(states)
    b = np.zeros(task.N_SPOTS, np.int32)
    if busy >= 0 and state[busy] in (task.INITIAL, task.ASSIGNED_HUMAN):
        b[busy] = task.BUSY_HUMAN
    d = planner.Decision(
        state=state, busy=b, human_remaining=remaining if b.any() else 0.0, t_h=T_H, t_r=T_R,
        robot_can=np.asarray(robot_can), human_can=np.asarray(human_can), p_f=p[0], p_e=p[1],
        c_f=141.3, c_v=141.3, c_e=282.6,
    )
    plan = planner.Planner(SOLVER).plan(d)
    assert plan.status in ("optimal", "feasible", "fallback", "idle")
    assert (plan.reject == (state == task.ASSIGNED_ROBOT_WRONG)).all()
    if plan.action != task.R_NONE:
        s = plan.spot
        assert 0 <= s < task.N_SPOTS and b[s] == task.BUSY_NONE
        if plan.action == task.R_RETURN:
            assert state[s] == task.MISPLACED
        else:
            assert state[s] in (task.INITIAL, task.ASSIGNED_HUMAN, task.ASSIGNED_ROBOT_CORRECT, task.ASSIGNED_ROBOT_WRONG)
            assert robot_can[s]
            pred = task.predecessor()[s]
            assert pred < 0 or state[pred] == task.PLACED_CORRECT  # precedence holds at start
    assert not (plan.assign & (state == task.PLACED_CORRECT)).any()


@pytest.mark.parametrize("override, key", [
    ("scenario.name=moon", "scenario.name"),
    ("scenario.sim2022.timing=fast", "scenario.sim2022.timing"),
    ("scenario.sim2022.robot_px_per_s=0", "scenario.sim2022.robot_px_per_s"),
    ("scenario.robot_time_ratio=-1", "scenario.robot_time_ratio"),
    ("human.policy=robotic", "human.policy"),
    ("planner.keep_startable=never", "planner.keep_startable"),
    ("planner.robot_switch=cf", "planner.robot_switch"),
    ("planner.assign_when=later", "planner.assign_when"),
    ("estimator.wrong_assign_class=follow", "estimator.wrong_assign_class"),
    ("estimator.error_observed_at=never", "estimator.error_observed_at"),
    ("robot.plan_time_s=-2", "robot.plan_time_s"),
])
def test_world_keys_are_checked(override, key):
    from conftest import compose_cfg

    with pytest.raises(validate.ConfigError, match=key.replace(".", r"\.")):
        validate.check(compose_cfg("dynamics=event", override))


def test_sim2022_stock_must_cover_the_pattern():
    from conftest import compose_cfg

    with pytest.raises(validate.ConfigError, match="needs 5"):
        validate.check(compose_cfg("scenario=sim2022", "scenario.human_stock=4"))
    validate.check(compose_cfg("scenario=sim2022"))


@pytest.mark.parametrize("overrides, words", [
    (["planner=nonadaptive_e0", "planner.fixed_p_e=0.2"], "planner.fixed_p_e=0.2: planner 'nonadaptive_e0' plans with"),
    (["planner=nonadaptive_e035", "planner.adaptive=true"], "planner.adaptive=True: planner 'nonadaptive_e035'"),
    (["human.drift.p_follow=0.9"], "human.drift.p_follow=0.9: has no effect without human.drift.at_fraction"),
    (["scenario=sim2022", "scenario.pattern=B"], "scenario.pattern='B': the sim2022 world has its own fixed pattern"),
    (["robot.durations=measured", "~robot.measured_s.RT2"], "missing ['RT2']"),
    (["population=study", "population.patterns=[B,Z]"], "population.patterns=['B', 'Z']: unknown ['Z']"),
    (["population=study", "dynamics=mjx"], "population.think_time=True: allowed with dynamics=mjx: false"),
    (["population.held_out_folds=3"], "population.held_out_folds=3: allowed with population.kind='cell': null"),
    (["scenario.robot_table.green=RT9"], "scenario.robot_table.green='RT9': allowed: an entry of scenario.robot_trip_m"),
    (["solver.allocation=classes"], "solver.allocation='classes': allowed with planner.startable_ties='solver': no"),
    (["human.drift.at_fraction=0.5"], "human.drift.at_fraction=0.5: a change with nothing to change to"),
    (["human.drift.at_fraction=0.5", "human.drift.p_follow=0.9", "human.drift.to_fraction=0.3"],
     "human.drift.to_fraction=0.3: the change would end before it starts"),
    (["human.drift.to_fraction=0.8"], "human.drift.to_fraction=0.8: a gradual change needs its start"),
    (["human.speed=1e-30"], "human.speed=1e-30: the human's longest subtask then takes"),
    (["scenario=sim2022", "human.speed=1e-4"], "human.speed=0.0001: the human's longest subtask then takes"),
    (["robot.sa_dwell_s=1e38"], "robot.sa_dwell_s=1e+38: the robot's longest action then takes"),
    (["episode.timeout_s=5"], "longer than episode.timeout_s=5: no episode could finish"),
    (["solver.cost_scale=2147483647"], "solver.cost_scale=2147483647: must be an integer >= 1 and <= 1000000"),
])
@pytest.mark.slow
def test_rules_across_keys(overrides, words):
    with pytest.raises(validate.ConfigError) as e:
        validate.check(compose_cfg(*overrides))
    assert words in str(e.value)


def test_actions_that_fit_an_episode_pass():
    validate.check(compose_cfg("human.speed=0.05"))  # slow, but each subtask fits in the 3 h cap
    validate.check(compose_cfg("episode.timeout_s=300", "human.drift.at_fraction=0.5", "human.drift.p_error=0.8"))


def test_the_class_allocation_passes_with_an_explicit_tie_rule():
    for ties in ("robot", "human"):
        validate.check(compose_cfg("solver.allocation=classes", f"planner.startable_ties={ties}"))


def test_planner_options_pass_and_an_adaptive_planner_ignores_fixed_beliefs():
    for name in validate.PLANNERS:
        validate.check(compose_cfg(f"planner={name}"))
    validate.check(compose_cfg("planner=adaptive", "planner.fixed_p_e=0.3"))  # never read: not mislabelled


def test_unknown_keys_are_named_with_the_closest_valid_ones():
    assert validate.unknown_keys({"human": {"p_folow": 1, "p_error": 0.1}, "n_humans": 3}) == ["human.p_folow"]
    msg = validate.unknown_key_message("human.p_folow")
    assert "unknown key" in msg and "human.p_follow" in msg and "+" not in msg
