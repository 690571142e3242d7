"""One interface, one test suite: every dynamics backend through the same checks.

Each backend is built from the composed config, as a run builds it
(``simulate.build``), and is checked against ``dynamics.base.Dynamics``: the
calls the engine makes are declared there and implemented by each backend;
the backend's state initialises under jit; a human action's timing is
positive and finite; a robot action's red-light intervals lie inside its
duration; one round runs under jit; and a few episodes run to the end with
the task's invariants (blocks conserved, clocks monotone, every episode ends
with a status).
"""

from __future__ import annotations

import ast
import inspect

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import compose_cfg
from hrcsim.dynamics import base, event, mjx
from hrcsim.model import state as state_lib
from hrcsim.model import task
from hrcsim.run import engine, metrics, population, simulate

BACKENDS = ("event", "mjx")
CLASSES = {"event": event.EventDynamics, "mjx": mjx.MjxDynamics}
TOL_S = 1e-4  # float32 times of one action
N_EPISODES = 2
HUMAN_ACTS = (task.H_DO, task.H_DO_ASSIGNED, task.H_RETURN, task.H_ASSIGN, task.H_REJECT)
ROBOT_ACTS = (task.R_DO, task.R_DO_ASSIGNED, task.R_RETURN)


def _cfg(name):
    return compose_cfg(f"dynamics={name}", "solver.processes=1", "seed=7", "human.p_follow=0.3",
                       "human.p_error=0.6")


@pytest.fixture(scope="module", params=BACKENDS)
def built(request):
    """(cfg, engine) of a backend; the engine is the one ``simulate`` reuses for the same config."""
    cfg = _cfg(request.param)
    _, eng, pool = simulate.build(cfg)
    pool.close()
    return cfg, eng


@pytest.fixture(scope="module")
def batch(built):
    """(params, initial state) of a tiny batch, as ``simulate`` makes them."""
    cfg, eng = built
    table = population.episodes([population.cell_from_config(cfg.human, cfg.planner)], N_EPISODES)
    ep = population.params(table, np.arange(len(table)), int(cfg.seed))
    ep = ep._replace(dyn=jnp.asarray(eng.dyn.episode_data(np.asarray(ep.human.speed)), jnp.float32))
    return ep, eng.init(ep)


@pytest.fixture(scope="module")
def run(built):
    cfg, _ = built
    return simulate.simulate(cfg, [population.cell_from_config(cfg.human, cfg.planner)], N_EPISODES)


def _first(tree):
    return jax.tree.map(lambda x: x[0], tree)


# ------------------------------------------------------------------ the interface
def _calls_on(module, owner: tuple[str, ...]) -> set[str]:
    """Attributes ``<owner>.X`` used in ``module``, e.g. owner ('self', 'dyn') for ``self.dyn.X``."""
    tree = ast.parse(inspect.getsource(module))
    found = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        chain, v = [], node.value
        while isinstance(v, ast.Attribute):
            chain.append(v.attr)
            v = v.value
        if isinstance(v, ast.Name) and tuple([v.id, *reversed(chain)]) == owner:
            found.add(node.attr)
    return found


def _interface_calls() -> set[str]:
    """Everything the engine, the run loop and the tables ask of a backend."""
    return (_calls_on(engine, ("self", "dyn")) | _calls_on(simulate, ("eng", "dyn"))
            | _calls_on(metrics, ("dyn",)))


def test_the_base_class_declares_every_call_on_a_backend():
    calls = _interface_calls()
    declared = set(base.Dynamics.__abstractmethods__)
    assert "round_loop" in calls and "human_starts" in calls  # the parse found the engine's calls
    assert calls <= declared, f"called but not declared in dynamics/base.py: {sorted(calls - declared)}"
    assert declared <= calls, f"declared but never called: {sorted(declared - calls)}"


@pytest.mark.parametrize("name", BACKENDS)
def test_each_backend_implements_every_declared_method(name):
    cls = CLASSES[name]
    assert issubclass(cls, base.Dynamics) and not inspect.isabstract(cls)
    for method in base.Dynamics.__abstractmethods__:
        impl = getattr(cls, method)
        assert impl is not getattr(base.Dynamics, method), (name, method)
        have = inspect.signature(impl).parameters
        want = inspect.signature(getattr(base.Dynamics, method)).parameters
        assert list(have) == list(want), (name, method)


def test_the_engine_does_not_ask_which_backend_runs():
    tree = ast.parse(inspect.getsource(engine))
    attrs = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    assert not attrs & {"physical", "kinematics", "light_tie_to_robot", "name"}  # flags of a backend
    assert not names & {"isinstance", "EventDynamics", "MjxDynamics"}
    probes = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "getattr"
              and "dyn" in ast.unparse(n.args[0])]
    assert not probes, [ast.unparse(p) for p in probes]


# ------------------------------------------------------------------- one episode
@pytest.mark.slow
def test_backend_state_initialises_under_jit(built, batch):
    _, eng = built
    phys = jax.jit(eng.dyn.init_state)()
    batched = jax.jit(jax.vmap(lambda _: eng.dyn.init_state()))(jnp.arange(N_EPISODES))
    assert jax.tree.structure(phys) == jax.tree.structure(batch[1].phys)
    for one, many, inited in zip(jax.tree.leaves(phys), jax.tree.leaves(batched), jax.tree.leaves(batch[1].phys)):
        assert many.shape == (N_EPISODES, *one.shape) == inited.shape
        assert not np.isnan(np.asarray(one, float)).any()
        np.testing.assert_array_equal(many, inited)


def _human_starts(eng, ep, s):
    """HumanStart of every human action at every spot (with the spot's color), vmapped, jitted."""
    acts = np.repeat(HUMAN_ACTS, task.N_SPOTS)
    spots = np.tile(np.arange(task.N_SPOTS), len(HUMAN_ACTS))
    colors = np.asarray(eng.colors)[spots]
    keys = jax.random.split(jax.random.PRNGKey(0), len(acts))

    def one(a, sp, c, k):
        return eng.dyn.human_starts(ep, s, a, sp, c, k)

    phys, start = jax.jit(jax.vmap(one))(jnp.asarray(acts), jnp.asarray(spots), jnp.asarray(colors), keys)
    return acts, jax.device_get(start)


def test_human_action_timing_is_positive_and_finite(built, batch):
    _, eng = built
    ep, s = _first(batch[0]), _first(batch[1])
    acts, start = _human_starts(eng, ep, s)
    walks = task.human_walks(acts)
    assert np.isfinite(start.told_s).all() and (start.told_s >= 0).all()
    assert (start.told_s[walks] > 0).all()
    assert np.isfinite(start.travel_m).all() and (start.travel_m >= 0).all()
    # The action ends after its start, not before its nominal end (transients and waits only add);
    # inf: the backend marks the end as it steps.
    end = start.end
    known = np.isfinite(end)
    assert (end[known] >= float(s.t) + start.told_s[known] - TOL_S).all()
    assert not np.isnan(end).any()


def _robot_starts(eng, ep, s):
    acts = np.repeat(ROBOT_ACTS, task.N_SPOTS)
    spots = np.tile(np.arange(task.N_SPOTS), len(ROBOT_ACTS))
    keys = jax.random.split(jax.random.PRNGKey(1), len(acts))
    phys, start = jax.jit(jax.vmap(lambda a, sp, k: eng.dyn.robot_starts(ep, s, a, sp, k)))(
        jnp.asarray(acts), jnp.asarray(spots), keys)
    return acts, jax.device_get(start)


def test_robot_red_light_lies_inside_the_action(built, batch):
    _, eng = built
    ep, s = _first(batch[0]), _first(batch[1])
    _, r = _robot_starts(eng, ep, s)
    t = float(s.t)
    end = np.where(np.isfinite(r.end), r.end, np.inf)  # inf: the end is measured as the robot is stepped
    assert (r.end > t).all() and np.isfinite(r.travel_m).all() and (r.travel_m >= 0).all()
    for lo, hi in ((r.sa_start, r.sa_end), (r.pass_start, r.pass_end)):
        known = np.isfinite(lo)
        assert (lo[known] >= t - TOL_S).all() and (lo[known] <= end[known] + TOL_S).all()
        both = known & np.isfinite(hi)
        assert (hi[both] >= lo[both] - TOL_S).all() and (hi[both] <= end[both] + TOL_S).all()


# ------------------------------------------------------------------------ a round
@pytest.mark.slow
def test_one_round_runs_under_jit(built, batch):
    _, eng = built
    ep, s0 = batch
    s1 = eng.advance(ep, s0)
    assert jax.tree.structure(s1) == jax.tree.structure(s0)
    for a, b in zip(jax.tree.leaves(s0), jax.tree.leaves(s1)):
        assert a.shape == b.shape and a.dtype == b.dtype
    view = jax.device_get(eng.view(ep, s1))
    status = np.asarray(s1.status)
    # A round ends each episode waiting for a plan (the robot waits for the human's first action first).
    assert ((status != task.RUNNING) | view.pending).all()
    assert (np.asarray(s1.t) >= 0).all()
    # No plan for anyone: the robot stays idle, and the next round goes on.
    p_f, p_e = eng.beliefs_used(view)
    arrays = engine.stack_plans([], np.array([], int), N_EPISODES, p_f, p_e)
    s2 = eng.advance(ep, eng.apply_plans(ep, s1, *arrays))
    assert (np.asarray(s2.t) >= np.asarray(s1.t)).all()


def test_measures_are_one_column_per_episode(built, batch):
    _, eng = built
    m = eng.dyn.measures(jax.device_get(batch[1].phys))
    assert isinstance(m, base.Measures)
    for col in m:
        assert np.shape(col) == (N_EPISODES,)


# -------------------------------------------------------------- whole episodes
def test_episodes_end_with_a_status_and_keep_the_task_invariants(built, run):
    cfg, _ = built
    df, acts = run.episodes, run.actions
    assert len(df) == N_EPISODES and set(df.status) <= set(task.STATUS_NAMES) - {"running"}
    assert (df.status == "done").all()
    # Blocks are conserved: each color's stock plus what lies on the spots is what there was.
    total = cfg.scenario.human_stock + cfg.scenario.robot_stock
    on_spots = task.N_SPOTS // task.N_COLORS
    for color in task.COLORS:
        assert (df[f"stock_human_{color}"] + df[f"stock_robot_{color}"] + on_spots == total).all(), color
    for row, a in acts.groupby("row"):
        assert (a.t_end >= a.t_start - TOL_S).all()
        assert (a.t_end.diff().dropna() >= -TOL_S).all(), row  # logged in completion order
        for agent in (state_lib.AGENT_HUMAN, state_lib.AGENT_ROBOT):
            own = a[(a.agent == agent) & (a.t_end > a.t_start)].sort_values("t_start")
            assert (own.t_start.to_numpy()[1:] >= own.t_end.to_numpy()[:-1] - TOL_S).all(), (row, agent)
        robot = a[a.agent == state_lib.AGENT_ROBOT]
        for lo, hi in (("sa_start", "sa_end"), ("pass_start", "pass_end")):
            r = robot[robot[lo].notna()]
            assert (r[lo] >= r.t_start - TOL_S).all() and (r[hi] <= r.t_end + TOL_S).all(), (row, lo)
            assert (r[hi] >= r[lo] - TOL_S).all(), (row, lo)
