"""Checks of a composed config before any work starts.

Each failure names the key, the value and what is allowed, and all failures
are reported together. The CLI turns a ``ConfigError`` into a message and a
non-zero exit code, without a traceback.
"""

from __future__ import annotations

import math

from hrcsim.errors import UserError
from hrcsim.model import scenario as scenario_mod
from hrcsim.model import task
from hrcsim.planning.planner import ASSIGN_WHEN, FIXED_ALLOCATION, KEEP_STARTABLE, ROBOT_SWITCH
from hrcsim.dynamics import kinematics

PLANNERS = ("adaptive", "nonadaptive_e0", "nonadaptive_e035")
DYNAMICS = ("event", "mjx")
ROBOT_DURATIONS = ("nominal", "measured")
MAX_CONTROL_PERIOD_S = 0.2  # mjx: the human servo constant (0.2 s); coarser periods skip the 5 cm arrival band
MAX_ROBOT_SPEED_MPS = 1.0  # mjx: the robot base's per-axis ctrlrange in the scene
HUMAN_POLICIES = ("spec", "sim2022")  # human.policy: SPEC §4, or the 2022 reference human (SPEC §11.3)
WRONG_ASSIGN_CLASSES = ("assign", "other")
ERROR_OBSERVED_AT = ("placement", "selection")
SIM2022_TIMING = ("nominal", "as_run")


def _check_sim2022(e: list, s, stocks: bool) -> None:
    """The 2022 world's geometry: four stand points per agent, positive speeds, a full pattern."""
    g = s.sim2022
    for key in ("human_table_px", "robot_table_px"):
        v = list(getattr(g, key))
        if len(v) != 2 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v):
            e.append(f"scenario.sim2022.{key}={v!r}: must be an [x, y] point in pixels")
    for key in ("human_ws_px", "robot_ws_px"):
        v = [list(p) for p in getattr(g, key)]
        if len(v) != task.N_WORKSPACES or any(len(p) != 2 for p in v):
            e.append(f"scenario.sim2022.{key}={v!r}: must be {task.N_WORKSPACES} [x, y] points, W1..W4")
    for key in ("human_px_per_s", "robot_px_per_s", "m_per_px"):
        _positive(e, f"scenario.sim2022.{key}", getattr(g, key))
    _nonneg(e, "scenario.sim2022.robot_extra_s", g.robot_extra_s)
    _nonneg(e, "scenario.sim2022.table_zone_px", g.table_zone_px)
    if g.timing not in SIM2022_TIMING:
        e.append(f"scenario.sim2022.timing={g.timing!r}: allowed: {list(SIM2022_TIMING)}")
    for key in ("step_s", "carry_step_s", "robot_step_px"):
        _positive(e, f"scenario.sim2022.{key}", getattr(g, key))
    _nonneg(e, "scenario.sim2022.robot_arrive_px", g.robot_arrive_px)
    far = list(g.human_far_ws)
    if not all(isinstance(w, int) and 1 <= w <= task.N_WORKSPACES for w in far):
        e.append(f"scenario.sim2022.human_far_ws={far!r}: allowed: workspace numbers 1..{task.N_WORKSPACES}")
    cols = [list(ws) for ws in g.colors]
    if (len(cols) != task.N_WORKSPACES or any(len(ws) != task.SPOTS_PER_WORKSPACE for ws in cols)
            or any(c not in task.COLORS for ws in cols for c in ws)):
        e.append(f"scenario.sim2022.colors={cols!r}: must be {task.N_WORKSPACES} lists of "
                 f"{task.SPOTS_PER_WORKSPACE} colors from {list(task.COLORS)}")
    elif stocks and isinstance(s.human_stock, int):
        for c in task.COLORS:
            k = sum(ws.count(c) for ws in cols)
            have = s.human_stock + (0 if s.shared_stock else s.robot_stock)
            if have < k:
                e.append(f"scenario.human_stock={s.human_stock!r}: the pattern needs {k} {c} blocks")


class ConfigError(UserError):
    """A config value outside what the model allows."""


def _prob(errors, key, v, allow_none=False):
    if v is None and allow_none:
        return
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not (0.0 <= float(v) <= 1.0) or math.isnan(v):
        errors.append(f"{key}={v!r}: must be a probability in [0, 1]")


def _positive(errors, key, v):
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not float(v) > 0 or not math.isfinite(v):
        errors.append(f"{key}={v!r}: must be a positive finite number")


def _nonneg(errors, key, v):
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not float(v) >= 0 or not math.isfinite(v):
        errors.append(f"{key}={v!r}: must be a finite number >= 0")


def _int_at_least(errors, key, v, lo):
    if not isinstance(v, int) or isinstance(v, bool) or v < lo:
        errors.append(f"{key}={v!r}: must be an integer >= {lo}")


def check(cfg) -> None:
    """Raise ``ConfigError`` listing every invalid value of a run config."""
    e: list[str] = []
    h = cfg.human
    for k in ("p_follow", "p_error", "p_reject", "p_self_correct"):
        _prob(e, f"human.{k}", getattr(h, k))
    _positive(e, "human.speed", h.speed)
    _positive(e, "human.close_weight", h.close_weight)
    _positive(e, "human.far_weight", h.far_weight)
    _nonneg(e, "human.assign_time_s", h.assign_time_s)
    _nonneg(e, "human.reject_time_s", h.reject_time_s)
    if len(h.assign_poly) != 3:
        e.append(f"human.assign_poly={list(h.assign_poly)!r}: must hold 3 coefficients (a p^2 + b p + c)")
    _prob(e, "human.drift.at_fraction", h.drift.at_fraction, allow_none=True)
    _prob(e, "human.drift.p_follow", h.drift.p_follow, allow_none=True)
    _prob(e, "human.drift.p_error", h.drift.p_error, allow_none=True)

    s = cfg.scenario
    world = getattr(s, "name", "kitting")
    if world not in scenario_mod.WORLDS:
        e.append(f"scenario.name={world!r}: allowed: {list(scenario_mod.WORLDS)}")
    try:
        patterns = scenario_mod.load_patterns(s.patterns_file)
    except (OSError, ValueError, KeyError) as exc:
        e.append(f"scenario.patterns_file={s.patterns_file!r}: cannot be read as a patterns file ({exc})")
        patterns = {}
    _check_sim2022(e, s, stocks=world == "sim2022")
    if world == "sim2022":
        patterns = {}  # the 2022 world has its own fixed pattern
    elif patterns and s.pattern not in patterns:
        e.append(f"scenario.pattern={s.pattern!r}: unknown pattern; allowed: {sorted(patterns)}")
    for k, v in dict(s.human_trip_m).items():
        _positive(e, f"scenario.human_trip_m.{k}", v)
    for k, v in dict(s.robot_trip_m).items():
        _positive(e, f"scenario.robot_trip_m.{k}", v)
    _nonneg(e, "scenario.d_handle_m", s.d_handle_m)
    _int_at_least(e, "scenario.human_stock", s.human_stock, 0)
    _int_at_least(e, "scenario.robot_stock", s.robot_stock, 0)
    if getattr(s, "robot_time_ratio", None) is not None:
        _positive(e, "scenario.robot_time_ratio", s.robot_time_ratio)
    if patterns and s.pattern in patterns and isinstance(s.human_stock, int) and isinstance(s.robot_stock, int):
        need = {c: patterns[s.pattern].count(c) for c in task.COLORS}
        for c, k in need.items():
            if s.human_stock + s.robot_stock < k:
                e.append(
                    f"scenario.human_stock + scenario.robot_stock = {s.human_stock + s.robot_stock}: "
                    f"pattern {s.pattern} needs {k} {c} blocks; the task cannot be completed"
                )

    if h.policy not in HUMAN_POLICIES:
        e.append(f"human.policy={h.policy!r}: allowed: {list(HUMAN_POLICIES)}")

    r = cfg.robot
    if r.durations not in ROBOT_DURATIONS:
        e.append(f"robot.durations={r.durations!r}: allowed: {list(ROBOT_DURATIONS)}")
    for k, v in dict(r.nominal_s).items():
        _positive(e, f"robot.nominal_s.{k}", v)
    for k, v in dict(r.measured_s).items():
        _positive(e, f"robot.measured_s.{k}", v)
    _nonneg(e, "robot.sa_dwell_s", r.sa_dwell_s)
    _nonneg(e, "robot.plan_time_s", r.plan_time_s)
    if r.plan_time_s and cfg.dynamics.name == "mjx":
        e.append(f"robot.plan_time_s={r.plan_time_s!r}: allowed with dynamics=mjx: 0 (planning time is event-only)")

    est = cfg.estimator
    _int_at_least(e, "estimator.grid_f", est.grid_f, 2)
    _int_at_least(e, "estimator.grid_e", est.grid_e, 2)
    _int_at_least(e, "estimator.window", est.window, 1)
    _prob(e, "estimator.prior_f", est.prior_f)
    _prob(e, "estimator.prior_e", est.prior_e)
    _prob(e, "estimator.empty_lead", est.empty_lead)
    _positive(e, "estimator.lead_weight", est.lead_weight)
    if not (isinstance(est.eps, (int, float)) and 0 < est.eps < 1):
        e.append(f"estimator.eps={est.eps!r}: must be in (0, 1)")
    _positive(e, "estimator.sn_scale", est.sn_scale)
    if est.wrong_assign_class not in WRONG_ASSIGN_CLASSES:
        e.append(f"estimator.wrong_assign_class={est.wrong_assign_class!r}: allowed: {list(WRONG_ASSIGN_CLASSES)}")
    if est.error_observed_at not in ERROR_OBSERVED_AT:
        e.append(f"estimator.error_observed_at={est.error_observed_at!r}: allowed: {list(ERROR_OBSERVED_AT)}")

    p = cfg.planner
    if p.name not in PLANNERS:
        e.append(f"planner.name={p.name!r}: allowed: {list(PLANNERS)}")
    _prob(e, "planner.fixed_p_f", p.fixed_p_f)
    _prob(e, "planner.fixed_p_e", p.fixed_p_e)
    _positive(e, "planner.assumed_human_speed", p.assumed_human_speed)
    _nonneg(e, "planner.cf_factor", p.cf_factor)
    _nonneg(e, "planner.ce_factor", p.ce_factor)
    if p.keep_startable not in KEEP_STARTABLE:
        e.append(f"planner.keep_startable={p.keep_startable!r}: allowed: {list(KEEP_STARTABLE)}")
    if p.robot_switch not in ROBOT_SWITCH:
        e.append(f"planner.robot_switch={p.robot_switch!r}: allowed: {list(ROBOT_SWITCH)}")
    if p.assign_when not in ASSIGN_WHEN:
        e.append(f"planner.assign_when={p.assign_when!r}: allowed: {list(ASSIGN_WHEN)}")
    if p.fixed_allocation not in FIXED_ALLOCATION:
        e.append(f"planner.fixed_allocation={p.fixed_allocation!r}: allowed: {list(FIXED_ALLOCATION)}")
    _nonneg(e, "planner.assign_lag_s", p.assign_lag_s)

    sv = cfg.solver
    _positive(e, "solver.time_limit_s", sv.time_limit_s)
    _int_at_least(e, "solver.num_search_workers", sv.num_search_workers, 1)
    _int_at_least(e, "solver.cost_scale", sv.cost_scale, 1)
    _int_at_least(e, "solver.max_retries", sv.max_retries, 0)
    _int_at_least(e, "solver.processes", sv.processes, 0)

    if cfg.dynamics.name not in DYNAMICS:
        e.append(f"dynamics.name={cfg.dynamics.name!r}: allowed: {list(DYNAMICS)}")
    _nonneg(e, "dynamics.duration_noise", cfg.dynamics.duration_noise)
    dy = cfg.dynamics
    if not (0 < dy.control_period_s <= MAX_CONTROL_PERIOD_S):
        e.append(f"dynamics.control_period_s={dy.control_period_s!r}: allowed: 0 < value <= {MAX_CONTROL_PERIOD_S}")
    if not (0 < dy.robot_speed_mps <= MAX_ROBOT_SPEED_MPS):
        e.append(f"dynamics.robot_speed_mps={dy.robot_speed_mps!r}: allowed: 0 < value <= {MAX_ROBOT_SPEED_MPS}")
    _positive(e, "dynamics.red_light_zone_m", dy.red_light_zone_m)
    _int_at_least(e, "dynamics.steps_per_iteration", dy.steps_per_iteration, 1)
    kin = getattr(dy, "kinematics", "room")
    if kin not in kinematics.MODES:
        e.append(f"dynamics.kinematics={kin!r}: allowed: {list(kinematics.MODES)}")
    elif kin != "room" and dy.name == "mjx":
        e.append(f"dynamics.kinematics={kin!r}: allowed with dynamics=mjx: ['room'] (the MJX room steps its agents)")

    _positive(e, "episode.timeout_s", cfg.episode.timeout_s)
    _int_at_least(e, "episode.max_decisions", cfg.episode.max_decisions, 1)
    _int_at_least(e, "episode.max_events", cfg.episode.max_events, 1)
    _int_at_least(e, "n_humans", cfg.n_humans, 1)
    _int_at_least(e, "batch_size", cfg.batch_size, 1)
    dev = str(getattr(cfg, "devices", "all"))
    if dev != "all" and not (dev.isdigit() and int(dev) >= 1):
        e.append(f"devices={dev!r}: allowed: 'all' or an integer >= 1 (JAX devices to split each batch over)")
    _int_at_least(e, "seed", cfg.seed, 0)
    _int_at_least(e, "episode_index", cfg.episode_index, 0)
    _check_render(e, cfg.render)
    if e:
        raise ConfigError("invalid configuration:\n  " + "\n  ".join(e))


RENDER_HEIGHT_PX = (120, 2160)
RENDER_MAX_FPS = 100.0  # a GIF frame lasts at least 10 ms


def _check_render(e: list, r) -> None:
    _positive(e, "render.frame_period_s", r.frame_period_s)
    _int_at_least(e, "render.max_frames", r.max_frames, 1)
    if r.t_end_s is not None:
        _positive(e, "render.t_end_s", r.t_end_s)
    lo, hi = RENDER_HEIGHT_PX
    if not isinstance(r.height, int) or isinstance(r.height, bool) or not lo <= r.height <= hi:
        e.append(f"render.height={r.height!r}: must be an integer number of pixels in [{lo}, {hi}]")
    if not isinstance(r.fps, (int, float)) or isinstance(r.fps, bool) or not 0 < r.fps <= RENDER_MAX_FPS:
        e.append(f"render.fps={r.fps!r}: must be a number in (0, {RENDER_MAX_FPS:g}] (frames per second)")
