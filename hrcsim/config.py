"""Structured configuration: the schema of every Hydra config group.

Each constant of the model has a field here; ``docs/model.md`` says where each
default comes from. The dataclasses are registered in Hydra's ConfigStore so
that a misspelt key or a wrong type fails at start-up, and ``validate``
checks value ranges before any simulation starts.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from omegaconf import MISSING

CONF_ENV = "HRCSIM_CONF"  # a folder to read the configs from instead of the package's


def conf_dir() -> str:
    """The Hydra config folder: ``$HRCSIM_CONF`` or the package's ``hrcsim/conf``."""
    env = os.environ.get(CONF_ENV)
    return str(Path(env).resolve()) if env else str(Path(__file__).resolve().parent / "conf")


@dataclass
class Sim2022Geometry:
    """The paper's 2022 simulation world (SPEC §11.2): points in pixels, speeds in pixels per second."""

    human_table_px: list = field(default_factory=lambda: [210.0, 340.0])
    robot_table_px: list = field(default_factory=lambda: [210.0, 500.0])
    # Stand points at the four workspaces W1..W4, per agent.
    human_ws_px: list = field(
        default_factory=lambda: [[717.0, 110.0], [1540.0, 100.0], [1540.0, 600.0], [850.0, 740.0]]
    )
    robot_ws_px: list = field(
        default_factory=lambda: [[849.0, 110.0], [1540.0, 233.0], [1540.0, 750.0], [717.0, 740.0]]
    )
    human_px_per_s: float = 200.0
    robot_px_per_s: float = 150.0
    robot_extra_s: float = 2.0  # added to every robot subtask time by the reference planner
    # Metres per pixel: the nominal human speed (1.2 m/s) covers human_px_per_s pixels a second.
    m_per_px: float = 0.006
    # Table exclusion: the human cannot reach its table while the busy robot is this close to its own.
    table_zone_px: float = 90.0
    human_far_ws: list = field(default_factory=lambda: [2, 3])  # far workspaces of the human (1-based)
    # nominal: both agents act in the planner's times; as_run: as the 2022 code's threads moved them
    # (SPEC §11.2): whole-second human legs in steps, carrying 1.5x slower, the robot in fixed pixel steps.
    timing: str = "nominal"
    step_s: float = 0.064  # one motion step of the 2022 code (time_step)
    carry_step_s: float = 0.096  # a human carrying step in its fast mode (time_step / 10 * rfast)
    robot_step_px: float = 9.6  # pixels per robot step
    robot_arrive_px: float = 10.0  # a robot leg ends this close to its goal
    # The fixed pattern, workspace by workspace (the reference's y/r/g/b named by hrcsim's colors).
    colors: list = field(default_factory=lambda: [
        ["orange"] * 4 + ["pink"], ["pink"] * 4 + ["green"], ["green"] * 4 + ["blue"], ["blue"] * 4 + ["orange"],
    ])


@dataclass
class ScenarioConfig:
    """The world and task (SPEC §2, §11): pattern, tables, distances, stocks."""

    # kitting: the user-study room (SPEC §2-3); sim2022: the paper's simulation world (SPEC §11).
    name: str = "kitting"
    pattern: str = "B"
    patterns_file: str = ""  # empty: the copy of the study's patterns.json shipped in the package
    # Which table of each agent holds each color.
    human_table: dict = field(
        default_factory=lambda: {"green": "HT1", "orange": "HT1", "pink": "HT2", "blue": "HT2"}
    )
    robot_table: dict = field(
        default_factory=lambda: {"green": "RT1", "orange": "RT2", "pink": "RT1", "blue": "RT2"}
    )
    # Round-trip walking distance per block, metres, from the study's travel logs.
    human_trip_m: dict = field(default_factory=lambda: {"HT1": 7.0, "HT2": 17.0})
    robot_trip_m: dict = field(default_factory=lambda: {"RT1": 4.0, "RT2": 12.0})
    # Equivalent distance of picking, scanning and placing (calibrated, SPEC §2).
    d_handle_m: float = 6.0
    human_stock: int = 10  # blocks of each color on the human's tables
    robot_stock: int = 8  # blocks of each color on the robot's tables
    # One table that both agents take from (sim2022); then human_stock is its stock per color.
    shared_stock: bool = False
    # Scale every robot time (planned and executed) so that the robot's total nominal time over the
    # 20 subtasks is this multiple of the human's at the planner's speed; null = the world's own times.
    robot_time_ratio: Optional[float] = None
    # Precedence of the 2022 world (SPEC §11.3): a spot counts as done for its chain successor once
    # an agent has taken it (block in hand), not only once its block is placed.
    release_on_selection: bool = False
    sim2022: Sim2022Geometry = field(default_factory=Sim2022Geometry)


@dataclass
class DriftConfig:
    """An optional change of the human's parameters part-way through the task."""

    at_fraction: Optional[float] = None  # fraction of spots placed correctly when it happens
    p_follow: Optional[float] = None
    p_error: Optional[float] = None


@dataclass
class HumanConfig:
    """The synthetic human of the simulation study (SPEC §4)."""

    p_follow: float = 0.6
    p_error: float = 0.1
    speed: float = 1.2  # m/s
    p_reject: float = 0.0
    p_self_correct: float = 0.0
    close_weight: float = 2.0  # weight of a close-table candidate in the H1/H4 draw
    far_weight: float = 2.0  # weight of a far-table candidate in the H2 draw
    # g(p_follow) = a p^2 + b p + c: probability that an own move is an assignment to the robot.
    assign_poly: list = field(default_factory=lambda: [0.3636, -1.356, 0.9982])
    assign_time_s: float = 2.0  # tablet time of an assignment to the robot (H2)
    reject_time_s: float = 5.0  # extra effort of rejecting a robot assignment (H6)
    # spec: the decision procedure of SPEC §4; sim2022: the 2022 reference human of SPEC §11.3.
    policy: str = "spec"
    cascade: bool = True  # sim2022: an erring human may place on top of an uncorrected wrong block
    take_back: bool = True  # sim2022: with nothing else to do, take back a tray block (a wrong one: double error)
    drift: DriftConfig = field(default_factory=DriftConfig)


@dataclass
class RobotConfig:
    """The robot's physical action times (SPEC §2)."""

    durations: str = "nominal"  # nominal | measured
    nominal_s: dict = field(default_factory=lambda: {"RT1": 55.0, "RT2": 75.0})
    measured_s: dict = field(default_factory=lambda: {"RT1": 140.0, "RT2": 158.0, "return": 170.0})
    sa_dwell_s: float = 10.0  # time the robot spends at the shared area per action (red light on)
    # Wait for the human's first action before the first plan (the study robot); false: plan at t = 0.
    waits_for_first_action: bool = True
    # Simulated seconds each plan takes before the robot's action starts (the 2022 code counted
    # its solver's wall time; dynamics=event only). 0: planning takes no simulated time.
    plan_time_s: float = 0.0


@dataclass
class EstimatorConfig:
    """The robot's belief update (SPEC §5)."""

    grid_f: int = 11
    grid_e: int = 11
    prior_f: float = 0.7
    prior_e: float = 0.1
    window: int = 3
    lead_weight: float = 10.0  # a: weight of an assignment to the robot among leading actions
    eps: float = 1e-3
    empty_lead: float = 0.95  # likelihood factor of an assignment with an empty history
    # Whether an assignment to the robot seen with an empty history moves the belief (the study
    # robot: yes, by empty_lead); false: an empty history gives a flat likelihood (2022 reference).
    empty_assign_informative: bool = True
    # Follow class of a wrong-color assignment to the robot: assign (F1, a leading action) or
    # other (F3, as the 2022 reference code codes it).
    wrong_assign_class: str = "assign"
    # When a human placement is judged right or wrong: at placement (the robot sees the block)
    # or at selection (the 2022 reference knows the action's type when it is chosen).
    error_observed_at: str = "placement"
    sn_scale: float = 0.1
    sn_shape: float = 0.1
    sn_loc_cap: float = 1.1
    normalise_transition: bool = True


@dataclass
class PlannerConfig:
    """Planner variant (SPEC §6)."""

    name: str = "adaptive"  # adaptive | nonadaptive_e0 | nonadaptive_e035
    adaptive: bool = True
    fixed_p_f: float = 1.0  # used when adaptive is false
    fixed_p_e: float = 0.0
    assumed_human_speed: float = 1.2  # m/s: the planner's model of every human (the study planner's)
    cf_factor: float = 1.5  # c_f = c_v = cf_factor * (max t^r + max t^h)
    ce_factor: float = 2.0  # c_e = ce_factor * c_f
    # "The robot keeps one startable subtask": no_correction = only while no wrong block awaits its
    # correction (both reference planners); always = the earlier hrcsim rule.
    keep_startable: str = "no_correction"
    # Assign a spot as soon as the human has taken its chain predecessor (block in hand).
    preassign: bool = True
    # Robot-side switching penalty of a spot assigned to the human: cv = c_v (SPEC §6);
    # tr_pf = t_r * p_f (the 2022 reference, SPEC §11.4.3).
    robot_switch: str = "cv"
    correction_load: bool = True  # pending corrections add their return times to the robot's load
    # Which of the human's feasible spots the robot assigns now: feasible = all of them; needed =
    # only those the schedule starts before the robot's first action ends (+ assign_lag_s): the
    # robot tells the human the rest at a later decision.
    assign_when: str = "feasible"
    assign_lag_s: float = 0.0
    # The allocation of a non-adaptive planner (adaptive: false): spec = SPEC §6's costs with the fixed
    # p_f, p_e; reference = the 2022 code's non-adaptive block (t_h; t_r (1 + x_human); no error term).
    fixed_allocation: str = "spec"


@dataclass
class SolverConfig:
    """CP-SAT settings and the host-side decision pool."""

    time_limit_s: float = 2.0  # wall-clock backstop per solve
    deterministic_limit: float = 1.0  # per-solve limit in CP-SAT deterministic time: repeats exactly
    seed: int = 0
    num_search_workers: int = 1
    presolve: bool = False  # CP-SAT presolve: off is faster on these small models (benchmarks/README.md)
    cost_scale: int = 100  # costs and durations are integers in units of 1/cost_scale s
    max_retries: int = 5  # no-good re-allocations before the greedy fallback
    processes: int = 0  # worker processes for a batch of decisions; 0 = one per core
    min_batch_for_pool: int = 64  # fewer pending decisions than this are solved in-process
    cache: bool = True
    schedule_memo: bool = True  # reuse a schedule across decisions that differ only in beliefs (exact)


@dataclass
class DynamicsConfig:
    """Which dynamics backend advances the episodes (SPEC §8)."""

    name: str = "event"  # event | mjx
    duration_noise: float = 0.0  # relative sd of human/robot durations (event dynamics)
    # event: room = travel transients and red-light zone of the MJX room in closed form; nominal = planner times
    kinematics: str = "room"
    # mjx only (docs/mjx.md): one control and one MJX step per period; every timer is a whole period.
    control_period_s: float = 0.05
    robot_speed_mps: float = 0.4  # robot base speed cap (study planner: 20 s more for 8 m more)
    red_light_zone_m: float = 1.0  # red light while the busy robot is this close to its SA stand point
    steps_per_iteration: int = 16  # physics operations per burst of the round loop (speed only)


@dataclass
class EpisodeConfig:
    timeout_s: float = 3 * 3600.0
    max_decisions: int = 128  # length of the per-episode belief trajectory record
    max_events: int = 4096  # safety cap on events per episode before it is marked stuck
    log_actions: int = 256  # rows of the per-episode action log (timeline, Gantt chart)


@dataclass
class PopulationConfig:
    """Where the humans come from: one behaviour (``cell``) or fitted to the real study (``study``)."""

    kind: str = "cell"  # cell | study
    data: str = ""  # study folder for kind=study; empty: $HRCSIM_STUDY_DIR or ../shared/study/dev
    patterns: list = field(default_factory=lambda: ["B", "C", "D"])


@dataclass
class StudyConfig:
    """The grid of the paper's simulation study (SPEC §10)."""

    p_follow: list = field(default_factory=lambda: [0.3, 0.6, 0.9])
    p_error: list = field(default_factory=lambda: [0.1, 0.4, 0.8])
    planners: list = field(default_factory=lambda: ["nonadaptive_e0", "nonadaptive_e035", "adaptive"])


@dataclass
class RenderConfig:
    """Pictures of one episode written by ``hrcsim render`` (docs/render.md)."""

    frame_period_s: float = 2.0  # sim time between frames (rounded up to whole model steps)
    max_frames: int = 400  # at most this many frames; a longer episode gets a longer period
    t_end_s: Optional[float] = None  # render up to this sim time; None = the whole episode
    height: int = 560  # pixels of the room view (the frame is at least as tall; its width follows)
    fps: float = 10.0  # playback rate of room.gif
    frames: bool = True  # write frames/frame_NNNN.png
    gif: bool = True  # write room.gif


@dataclass
class RunConfig:
    """Top-level config of ``hrcsim run``."""

    scenario: ScenarioConfig = MISSING
    human: HumanConfig = MISSING
    planner: PlannerConfig = MISSING
    dynamics: DynamicsConfig = MISSING
    solver: SolverConfig = MISSING
    robot: RobotConfig = field(default_factory=RobotConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    study: StudyConfig = field(default_factory=StudyConfig)
    population: PopulationConfig = field(default_factory=PopulationConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    n_humans: int = 200
    seed: int = 0
    batch_size: int = 4096  # episodes advanced together; results do not depend on it
    devices: str = "all"  # all | k: JAX devices each batch is split over (docs/performance.md)
    episode_index: int = 0  # the episode ``hrcsim render`` shows (its PRNG stream)
    out: Optional[str] = None
    quiet: bool = False


def register() -> None:
    """Register the schema and the group schemas in Hydra's ConfigStore."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name="run_schema", node=RunConfig)
    cs.store(group="scenario", name="scenario_schema", node=ScenarioConfig)
    cs.store(group="human", name="human_schema", node=HumanConfig)
    cs.store(group="planner", name="planner_schema", node=PlannerConfig)
    cs.store(group="dynamics", name="dynamics_schema", node=DynamicsConfig)
    cs.store(group="solver", name="solver_schema", node=SolverConfig)


def to_container(cfg: Any) -> dict:
    from omegaconf import OmegaConf

    return OmegaConf.to_container(cfg, resolve=True)
