"""Structured configuration: the schema of every Hydra config group.

Each constant of the model has a field here, declared with ``param(default, check, help)``:
its type, default, what it allows (a small ``Check``: ``PROB``, ``POSITIVE``, ``Int(lo, hi)``,
``OneOf(...)``, ``ListOf(...)``, ...) and what it means, in one place. ``hrcsim.validate``
derives the per-key checks from these declarations, ``hrcsim run --help`` and the key table of
``docs/model.md`` print them; ``docs/model.md`` also says where each default comes from. The
dataclasses are registered in Hydra's ConfigStore so that a wrong type fails at composition.
"""

from __future__ import annotations

import copy
import math
import os
import re
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from omegaconf import MISSING

CONF_ENV = "HRCSIM_CONF"  # a folder to read the configs from instead of the package's


def conf_dir() -> str:
    """The Hydra config folder: ``$HRCSIM_CONF`` or the package's ``hrcsim/conf``."""
    env = os.environ.get(CONF_ENV)
    return str(Path(env).resolve()) if env else str(Path(__file__).resolve().parent / "conf")


# --- What a key allows -------------------------------------------------------------------------
# Every leaf field below is declared with ``param(default, check, help)``: its constraint and its
# meaning live beside its type and default. ``hrcsim.validate`` applies the checks (plus a few
# rules across keys), ``hrcsim run --help`` and the key table of docs/model.md print them, and
# tests/test_config.py proves that every key has one and that a value it refuses exits 2.

INT32_MAX = 2**31 - 1  # counts and sizes become int32 arrays on the device
UINT32_MAX = 2**32 - 1  # JAX PRNG seeds and episode streams are 32-bit (x64 off): wider values collide


class Check(ABC):
    """What one key allows: the refused parts of a value, what is allowed, and values it refuses."""

    @abstractmethod
    def problems(self, v, root=None, key: str = "") -> list[tuple[str, Any, str]]:
        """``(key, value, phrase)`` for each refused part of ``v``; ``root``: the whole config."""

    @abstractmethod
    def describe(self) -> str:
        """What is allowed, as a noun phrase ("a probability in [0, 1]")."""

    @abstractmethod
    def bad(self) -> tuple:
        """Values this check refuses: the tests feed them to the CLI, the docs need none."""


class Leaf(Check):
    """A check of one value as a whole: ``why`` it is refused, or ``None`` when it is allowed."""

    def problems(self, v, root=None, key: str = "") -> list[tuple[str, Any, str]]:
        why = self.why(v, root)
        return [] if why is None else [(key, v, why)]

    @abstractmethod
    def why(self, v, root=None) -> Optional[str]:
        """The phrase that refuses ``v``, or ``None``."""


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _fmt(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


@dataclass(frozen=True)
class Num(Leaf):
    """A finite real number, optionally bounded; ``lo_open``/``hi_open`` exclude a bound."""

    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    hi_open: bool = False
    noun: str = "a number"

    def why(self, v, root=None):
        if not _is_number(v) or not math.isfinite(v):
            return f"must be {self.describe()}"
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return f"must be {self.describe()}"
        if self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)):
            return f"must be {self.describe()}"
        return None

    def describe(self):
        if self.lo is not None and self.hi is not None:
            return (f"{self.noun} in {'(' if self.lo_open else '['}{_fmt(self.lo)}, "
                    f"{_fmt(self.hi)}{')' if self.hi_open else ']'}")
        if self.lo is not None:
            return f"a finite {self.noun[2:]} {'>' if self.lo_open else '>='} {_fmt(self.lo)}"
        if self.hi is not None:
            return f"a finite {self.noun[2:]} {'<' if self.hi_open else '<='} {_fmt(self.hi)}"
        return f"a finite {self.noun[2:]}"

    def bad(self):
        out = [math.nan, math.inf]
        if self.lo is not None:
            out.insert(0, float(self.lo) if self.lo_open else float(self.lo) - 1.0)
        if self.hi is not None:
            out.insert(1, float(self.hi) if self.hi_open else float(self.hi) + 1.0)
        return tuple(out)


PROB = Num(0.0, 1.0, noun="a probability")
# solver.cost_scale: a finer time unit only slows the search; measured on one kitting decision set
# (n_humans=1, defaults): 3e6 solves every decision, 1e7 solves none within solver.deterministic_limit.
MAX_COST_SCALE = 1_000_000
# episode.max_unfinished_share: no cell of the paper grid in either world, at N = 1000, has an episode
# that ends timeout or stuck (docs/results/*/cells.md); 5 % keeps a rare stock-out from failing a run.
UNFINISHED_SHARE = 0.05
POSITIVE = Num(0.0, lo_open=True)
NONNEG = Num(0.0)
FINITE = Num()


@dataclass(frozen=True)
class Int(Leaf):
    """An integer in [lo, hi] (never a bool); ``hi`` defaults to what an int32 holds."""

    lo: int = 0
    hi: int = INT32_MAX

    def why(self, v, root=None):
        if isinstance(v, int) and not isinstance(v, bool) and self.lo <= v <= self.hi:
            return None
        return f"must be {self.describe()}"

    def describe(self):
        return f"an integer >= {self.lo} and <= {self.hi}"

    def bad(self):
        return (self.lo - 1, self.hi + 1, 10**20)


@dataclass(frozen=True)
class OneOf(Leaf):
    """One of a fixed set of names."""

    choices: tuple

    def why(self, v, root=None):
        return None if isinstance(v, str) and v in self.choices else f"allowed: {list(self.choices)}"

    def describe(self):
        return "one of " + ", ".join(self.choices)

    def bad(self):
        return ("no_such_choice",)


@dataclass(frozen=True)
class Bool(Leaf):
    """true or false."""

    def why(self, v, root=None):
        return None if isinstance(v, bool) else "must be true or false"

    def describe(self):
        return "true or false"

    def bad(self):
        return ("maybe",)


BOOL = Bool()


@dataclass(frozen=True)
class Text(Leaf):
    """A string; ``rule`` says what a rule across keys (``hrcsim.validate``) also asks of it."""

    rule: str = ""
    refused: tuple = ()  # values that rule refuses, for the tests

    def why(self, v, root=None):
        return None if isinstance(v, str) else f"must be {self.describe()}"

    def describe(self):
        return "a text" + (f": {self.rule}" if self.rule else "")

    def bad(self):
        return self.refused + ([1],)


@dataclass(frozen=True)
class Matches(Leaf):
    """A string that matches a regular expression, described in words."""

    pattern: str
    words: str
    refused: tuple

    def why(self, v, root=None):
        return None if isinstance(v, str) and re.fullmatch(self.pattern, v) else f"allowed: {self.words}"

    def describe(self):
        return self.words

    def bad(self):
        return self.refused


SHARD_RE = r"(0|[1-9][0-9]*)/([1-9][0-9]*)"


def shard_span(shard: Optional[str], n: int) -> tuple[int, int]:
    """Episodes ``[lo, hi)`` of shard ``"i/k"`` of a cell of ``n`` episodes (all of them for ``None``).

    The k parts are contiguous and as equal as can be (``lo = i * n // k``), so that shards
    0..k-1 in order are the episodes of the whole cell, each with its own PRNG stream."""
    if shard is None:
        return 0, n
    i, k = (int(x) for x in re.fullmatch(SHARD_RE, shard).groups())
    return i * n // k, (i + 1) * n // k


@dataclass(frozen=True)
class ShardOf(Leaf):
    """``"i/k"``: the i-th of k parts of a cell's episodes, 0 <= i < k <= n_humans, cells only."""

    def why(self, v, root=None):
        m = re.fullmatch(SHARD_RE, v) if isinstance(v, str) else None
        if m is None or int(m.group(1)) >= int(m.group(2)):
            return f"allowed: {self.describe()}"
        k = int(m.group(2))
        n = _lookup(root, "n_humans") if root is not None else None
        if isinstance(n, int) and not isinstance(n, bool) and k > n:
            return f"{k} shards of n_humans={n} episodes would leave some empty; allowed: {self.describe()}"
        if root is not None and _lookup(root, "population.kind") == "study":
            return "population=study runs every pattern's humans in one process; shards are for population=cell"
        return None

    def describe(self):
        return "i/k with integers 0 <= i < k <= n_humans (shard=0/4 is the first of 4 parts of the episodes)"

    def bad(self):
        return ("4/4", "1of4", "0/0", "-1/2")


@dataclass(frozen=True)
class PathTo(Leaf):
    """A path to a file or a folder (``kind``); ``""`` where ``empty`` says what it means instead."""

    kind: str = "file"  # file | folder
    exists: bool = True  # must exist already; else only: if it exists, it is a ``kind``
    empty: str = ""  # what "" means, when "" is allowed

    def why(self, v, root=None):
        if not isinstance(v, str):
            return f"must be {self.describe()}"
        if v == "" and self.empty:
            return None
        p = Path(v).expanduser()
        is_kind = p.is_dir() if self.kind == "folder" else p.is_file()
        if is_kind:
            return None
        if not self.exists and v != "" and not p.exists():
            above = next(a for a in p.absolute().parents if a.exists())
            return None if above.is_dir() else f"must be {self.describe()} ({above} is not a folder)"
        return f"must be {self.describe()}" + (" (it is not one)" if p.exists() else " (not found)")

    def describe(self):
        s = f"the path of an existing {self.kind}" if self.exists else f"the path of a {self.kind} (made if missing)"
        return s + (f"; empty: {self.empty}" if self.empty else "")

    def bad(self):
        return ("/dev/null",) if not self.exists else ("/no/such/path",)


@dataclass(frozen=True)
class Maybe(Check):
    """null, or what ``inner`` allows."""

    inner: Check
    means: str = ""  # what null means

    def problems(self, v, root=None, key=""):
        return [] if v is None else self.inner.problems(v, root, key)

    def describe(self):
        return self.inner.describe() + "; null" + (f": {self.means}" if self.means else "")

    def bad(self):
        return self.inner.bad()


@dataclass(frozen=True)
class ListOf(Check):
    """A list of ``min_len`` to ``max_len`` items, each allowed by ``item``."""

    item: Check
    min_len: int = 0
    max_len: Optional[int] = None

    def problems(self, v, root=None, key=""):
        if not isinstance(v, (list, tuple)):
            return [(key, v, f"must be {self.describe()}")]
        if len(v) < self.min_len or (self.max_len is not None and len(v) > self.max_len):
            return [(key, list(v), f"must be {self.describe()}")]
        return [p for i, x in enumerate(v) for p in self.item.problems(x, root, f"{key}[{i}]")]

    def describe(self):
        if self.max_len == self.min_len:
            n = f"a list of {self.min_len} items"
        elif self.max_len is None:
            n = f"a list of at least {self.min_len} items" if self.min_len > 1 else (
                "a non-empty list" if self.min_len else "a list")
        else:
            n = f"a list of {self.min_len} to {self.max_len} items"
        return f"{n}, each {self.item.describe()}"

    def bad(self):
        out = [[self.item.bad()[0]] * max(1, self.min_len)]
        if self.min_len:
            out.append([])
        return tuple(out)


@dataclass(frozen=True)
class MapOf(Check):
    """A mapping whose values ``values`` allows; ``keys`` (if given) checks its keys, ``required`` must be there."""

    values: Check
    keys: Optional[Check] = None
    required: tuple = ()

    def problems(self, v, root=None, key=""):
        if not isinstance(v, dict):
            return [(key, v, f"must be {self.describe()}")]
        out = []
        missing = [k for k in self.required if k not in v]
        if missing:
            out.append((key, dict(v), f"must give every one of {list(self.required)}; missing {missing}"))
        for k, x in v.items():
            why = None if self.keys is None else self.keys.why(k, root)
            if why is not None:
                out.append((f"{key}.{k}", x, f"unknown key; {why}"))
            out += self.values.problems(x, root, f"{key}.{k}")
        return out

    def describe(self):
        keys = f" ({self.keys.describe()})" if self.keys is not None else ""
        need = f", with every one of {', '.join(self.required)}" if self.required else ""
        return f"a mapping of names{keys} to {self.values.describe()}{need}"

    def bad(self):
        return ({},) if self.required else ({"x": self.values.bad()[0]},)


@dataclass(frozen=True)
class KeyOf(Leaf):
    """The name of an entry of each mapping at these dotted paths of the config."""

    paths: tuple

    def why(self, v, root=None):
        if root is None:
            return None if isinstance(v, str) else f"must be {self.describe()}"
        for path in self.paths:
            names = _lookup(root, path)
            if isinstance(names, dict) and v not in names:
                return f"allowed: an entry of {path}: {sorted(names)}"
        return None

    def describe(self):
        return "the name of an entry of " + " and of ".join(self.paths)

    def bad(self):
        return ("no_such_entry",)


def _lookup(root, dotted: str):
    for k in dotted.split("."):
        root = root.get(k) if isinstance(root, dict) else getattr(root, k, None)
    return root


def param(default, check: Check, help: str):
    """A config key: its default, what it allows and what it means (``--help``, docs/model.md)."""
    meta = {"check": check, "help": help}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return field(default=default, metadata=meta)


# Names the model defines (hrcsim.model.task, .scenario; hrcsim.planning.planner; hrcsim.dynamics.kinematics),
# spelt out here because the schema imports no model code; tests/test_config.py keeps them equal.
COLORS = ("green", "orange", "pink", "blue")
N_WORKSPACES = 4
SPOTS_PER_WORKSPACE = 5
WORLDS = ("kitting", "sim2022")
PLANNERS = ("adaptive", "nonadaptive_e0", "nonadaptive_e035", "oracle")
KEEP_STARTABLE = ("no_correction", "always")
ROBOT_SWITCH = ("cv", "tr_pf")
ASSIGN_WHEN = ("feasible", "needed")
FIXED_ALLOCATION = ("spec", "reference", "reference_pe")
FIRST_ACTION = ("shortest", "human_assigned", "shortest_then_assigned")
# planner.startable_ties: among allocations equal in z and human time, who gets the spots the robot could
# start now: left to the search (solver), or the robot (the human gets later spots), or the human.
STARTABLE_TIES = ("solver", "robot", "human")
KEEP_ONE_ASSIGNED = ("include", "fallback")
# planner.schedule_lags: the scheduling model's timing rules: none, or the 2022 scheduler's (its MILP,
# planner.py:255-262, 293-307, and the assignment subtask it adds, tasks.py:185-194).
SCHEDULE_LAGS = ("none", "code2022")
# estimator.pending_check: which pending assignments make a human action a following observation: those
# pending when it is chosen (action), or those the robot saw pending at its last decision or assignment
# (robot: the 2022 robot's copy of its assignment list, robot.py:405, 456, 471).
PENDING_CHECKS = ("action", "robot")
# solver.allocation: one boolean per remaining subtask ("items"), or one count per class of subtasks
# that the allocation model cannot tell apart ("classes": the same optimum, found faster; ties are
# broken by the canonical rule of ``planning.planner.q_from_counts`` instead of by the search).
ALLOCATIONS = ("items", "classes")
BUILDS = ("proto", "reference")  # solver.build: how the CP-SAT models are written (the same models either way)
KINEMATICS = ("room", "nominal")

# Sizes: each bound says what grows with the key, so a typo fails here rather than in an allocation.
# A cell keeps about 1 kB of host memory per episode (its row of the episode table, ~0.5 kB, and its
# episode record, ~0.4 kB; docs/performance.md): 10^6 humans are ~1 GB per cell (27 GB for the 27
# cells of ``hrcsim study``) and about an hour on an H100 host (100,000 mjx humans took 335 s).
MAX_N_HUMANS = 1_000_000
# A batch holds about 0.1 MB of state per episode on its device (benchmarks/README.md, Memory):
# 65,536 episodes are ~6.5 GB, what one GPU holds beside the compiled programs.
MAX_BATCH_SIZE = 65_536
# Rows of a per-episode record on the device (decisions, actions): 4,096 rows x 4,096 episodes of
# a default batch are ~1 GB; an episode of 20 subtasks uses a few hundred at most.
MAX_RECORD_ROWS = 4096
# population.held_out_folds: each fold keeps at least 2 of a pattern's 23 dev sessions (a variance)
MAX_FOLDS = 10
MAX_GRID = 101  # belief grid points per axis: grid_f x grid_e floats per episode (101^2: 40 kB)
MAX_WINDOW = 256  # remembered human actions: longer than any episode's history (20 subtasks + corrections)
MAX_CONTROL_PERIOD_S = 0.2  # mjx: the human servo constant (0.2 s); coarser periods skip the 5 cm arrival band
MAX_ROBOT_SPEED_MPS = 1.0  # mjx: the robot base's per-axis ctrlrange in the scene
RENDER_HEIGHT_PX = (120, 2160)
RENDER_MAX_FPS = 100.0  # a GIF frame lasts at least 10 ms
RENDER_MAX_FRAMES = 10_000  # PNG files written by one render


@dataclass
class Sim2022Geometry:
    """The paper's 2022 simulation world (the 2022 geometry, visualhci.py:247-319, main.py:44-45): points in pixels, speeds in pixels per second."""

    human_table_px: list = param([210.0, 340.0], ListOf(FINITE, 2, 2), "the human's table, [x, y] px")
    robot_table_px: list = param([210.0, 500.0], ListOf(FINITE, 2, 2), "the robot's table, [x, y] px")
    human_ws_px: list = param(
        [[717.0, 110.0], [1540.0, 100.0], [1540.0, 600.0], [850.0, 740.0]],
        ListOf(ListOf(FINITE, 2, 2), N_WORKSPACES, N_WORKSPACES),
        "the human's stand points at the workspaces W1..W4, [x, y] px",
    )
    robot_ws_px: list = param(
        [[849.0, 110.0], [1540.0, 233.0], [1540.0, 750.0], [717.0, 740.0]],
        ListOf(ListOf(FINITE, 2, 2), N_WORKSPACES, N_WORKSPACES),
        "the robot's stand points at the workspaces W1..W4, [x, y] px",
    )
    human_px_per_s: float = param(200.0, POSITIVE, "human walking speed, px/s")
    robot_px_per_s: float = param(150.0, POSITIVE, "robot speed, px/s")
    robot_extra_s: float = param(2.0, NONNEG, "s added to every robot subtask time by the reference planner")
    m_per_px: float = param(
        0.006, POSITIVE, "metres per pixel: the nominal human speed (1.2 m/s) covers human_px_per_s pixels a second"
    )
    table_zone_px: float = param(
        90.0, NONNEG, "table exclusion: the human cannot reach its table while the busy robot is this close to its own, px"
    )
    human_far_ws: list = param([2, 3], ListOf(Int(1, N_WORKSPACES)), "far workspaces of the human (1-based)")
    timing: str = param(
        "nominal", OneOf(("nominal", "as_run")),
        "nominal: both agents act in the planner's times; as_run: as the 2022 code's threads moved them "
        "(the 2022 geometry, visualhci.py:247-319, main.py:44-45): whole-second human legs in steps, carrying 1.5x slower, the robot in fixed pixel steps",
    )
    step_s: float = param(0.064, POSITIVE, "one motion step of the 2022 code (time_step), s")
    carry_step_s: float = param(0.096, POSITIVE, "a human carrying step in its fast mode (time_step / 10 * rfast), s")
    robot_step_px: float = param(9.6, POSITIVE, "pixels per robot step")
    robot_arrive_px: float = param(10.0, NONNEG, "a robot leg ends this close to its goal, px")
    colors: list = param(
        [["orange"] * 4 + ["pink"], ["pink"] * 4 + ["green"], ["green"] * 4 + ["blue"], ["blue"] * 4 + ["orange"]],
        ListOf(ListOf(OneOf(COLORS), SPOTS_PER_WORKSPACE, SPOTS_PER_WORKSPACE), N_WORKSPACES, N_WORKSPACES),
        "the fixed pattern, workspace by workspace (the reference's y/r/g/b named by hrcsim's colors)",
    )


@dataclass
class ScenarioConfig:
    """The world and task (the kitting room, paper §IV-A, §11): pattern, tables, distances, stocks."""

    name: str = param("kitting", OneOf(WORLDS), "the world: kitting = the user-study room (the kitting task, paper §IV-A); "
                      "sim2022 = the paper's simulation world (the 2022 simulator)")
    pattern: str = param("B", Text("a pattern of scenario.patterns_file (kitting); sim2022: 'sim2022'", ("Z",)),
                         "the kitting pattern to build")
    patterns_file: str = param("", PathTo("file", empty="the study's patterns.json shipped in the package"),
                               "the patterns file (JSON, the study's format)")
    human_table: dict = param(
        {"green": "HT1", "orange": "HT1", "pink": "HT2", "blue": "HT2"},
        MapOf(KeyOf(("scenario.human_trip_m",)), OneOf(COLORS), COLORS),
        "which of the human's tables holds each color",
    )
    robot_table: dict = param(
        {"green": "RT1", "orange": "RT2", "pink": "RT1", "blue": "RT2"},
        MapOf(KeyOf(("scenario.robot_trip_m", "robot.nominal_s")), OneOf(COLORS), COLORS),
        "which of the robot's tables holds each color",
    )
    human_trip_m: dict = param({"HT1": 7.0, "HT2": 17.0}, MapOf(POSITIVE),
                               "round-trip walking distance per block, m, by human table (the study's travel logs)")
    robot_trip_m: dict = param({"RT1": 4.0, "RT2": 12.0}, MapOf(POSITIVE),
                               "round-trip travel distance per block, m, by robot table (the study's travel logs)")
    d_handle_m: float = param(6.0, NONNEG, "equivalent distance of picking, scanning and placing, m (calibrated, the kitting room (paper §IV-A))")
    human_stock: int = param(10, Int(0), "blocks of each color on the human's tables (shared_stock: on the one table)")
    robot_stock: int = param(8, Int(0), "blocks of each color on the robot's tables")
    shared_stock: bool = param(False, BOOL, "one table that both agents take from (sim2022); "
                               "then human_stock is its stock per color")
    robot_time_ratio: Optional[float] = param(
        None, Maybe(POSITIVE, "the world's own times"),
        "scale every robot time (planned and executed) so that the robot's total nominal time over the "
        "20 subtasks is this multiple of the human's at the planner's speed",
    )
    release_on_selection: bool = param(
        False, BOOL, "precedence of the 2022 world (the 2022 human, human.py:162-345): a spot counts as done for its chain successor once "
        "an agent has taken it (block in hand), not only once its block is placed",
    )
    # The 2022 code marks a correction finished when the robot selects it (robot.py:371, the 2022 acting rule (robot.py:294-417)).
    release_correction_on_start: bool = param(
        False, BOOL, "a spot whose wrong block the robot removes (R3) is free for the human from the return's "
        "start, not only from its end (the 2022 code, the 2022 acting rule (robot.py:294-417)); the robot carries back the block it went for",
    )
    sim2022: Sim2022Geometry = field(default_factory=Sim2022Geometry)


@dataclass
class DriftConfig:
    """An optional change of the human's parameters part-way through the task."""

    at_fraction: Optional[float] = param(None, Maybe(PROB, "no drift"),
                                         "fraction of spots placed correctly when the change happens")
    p_follow: Optional[float] = param(None, Maybe(PROB, "unchanged"), "human.p_follow after the change")
    p_error: Optional[float] = param(None, Maybe(PROB, "unchanged"), "human.p_error after the change")
    to_fraction: Optional[float] = param(
        None, Maybe(PROB, "a step change at at_fraction"),
        "fraction of spots placed correctly when a gradual change is complete: from at_fraction to it the human's "
        "values move linearly (in that fraction) to the drift values (docs/humans.md)")


@dataclass
class HumanConfig:
    """The synthetic human of the simulation study (the paper's synthetic human, §VI)."""

    p_follow: float = param(0.6, PROB, "preference to follow the robot's assignments (P_follow)")
    p_error: float = param(0.1, PROB, "probability that a placement is wrong (P_error)")
    speed: float = param(1.2, POSITIVE, "walking speed, m/s")
    p_reject: float = param(0.0, PROB, "probability of rejecting an assignment from the robot")
    p_self_correct: float = param(0.0, PROB, "probability of correcting one's own wrong block")
    close_weight: float = param(2.0, POSITIVE, "weight of a close-table candidate in the H1/H4 draw")
    far_weight: float = param(2.0, POSITIVE, "weight of a far-table candidate in the H2 draw")
    assign_poly: list = param(
        [0.3636, -1.356, 0.9982], ListOf(FINITE, 3, 3),
        "[a, b, c] of g(p_follow) = a p^2 + b p + c: probability that an own move is an assignment to the robot",
    )
    assign_time_s: float = param(2.0, NONNEG, "tablet time of an assignment to the robot (H2), s")
    reject_time_s: float = param(5.0, NONNEG, "extra effort of rejecting a robot assignment (H6), s")
    policy: str = param("spec", OneOf(("spec", "sim2022")),
                        "spec: the decision procedure of the paper's synthetic human (§VI); sim2022: the 2022 reference human (human.py:162-345)")
    cascade: bool = param(True, BOOL, "sim2022: an erring human may place on top of an uncorrected wrong block")
    take_back: bool = param(True, BOOL, "sim2022: with nothing else to do, take back a tray block "
                            "(a wrong one: double error)")
    drift: DriftConfig = field(default_factory=DriftConfig)


@dataclass
class RobotConfig:
    """The robot's physical action times (the kitting room, paper §IV-A)."""

    durations: str = param("nominal", OneOf(("nominal", "measured")),
                           "the simulated robot's action times: the planner's (nominal_s) or the real robot's (measured_s)")
    nominal_s: dict = param({"RT1": 55.0, "RT2": 75.0}, MapOf(POSITIVE),
                            "the planner's robot action time by robot table, s")
    measured_s: dict = param({"RT1": 140.0, "RT2": 158.0, "return": 170.0}, MapOf(POSITIVE, required=("return",)),
                             "the real robot's median action time by robot table, and of a return, s")
    sa_dwell_s: float = param(10.0, NONNEG, "time the robot spends at the shared area per action (red light on), s")
    waits_for_first_action: bool = param(True, BOOL, "wait for the human's first action before the first plan "
                                         "(the study robot); false: plan at t = 0")
    first_plan_after: str = param(
        "action", OneOf(("action", "own_move")), "with waits_for_first_action: which human decision starts the "
        "first plan: action = any; own_move = any but an assignment to the robot (the study robot's code woke on "
        "the human's first own selection, docs/model.md), so the human may assign first",
    )
    plan_time_s: float = param(0.0, NONNEG, "simulated seconds each plan takes before the robot's action starts "
                               "(the 2022 code counted its solver's wall time; dynamics=event only)")


@dataclass
class EstimatorConfig:
    """The robot's belief update (the paper's belief updates, §IV-B)."""

    grid_f: int = param(11, Int(2, MAX_GRID), "grid points of the belief over P_follow")
    grid_e: int = param(11, Int(2, MAX_GRID), "grid points of the belief over P_error")
    prior_f: float = param(0.7, PROB, "Binomial prior over the P_follow grid indices")
    prior_e: float = param(0.1, PROB, "Binomial prior over the P_error grid indices")
    window: int = param(3, Int(1, MAX_WINDOW), "bounded memory k: the human actions the belief update looks back "
                        f"on ({MAX_WINDOW}: every action of an episode)")
    forgetting: float = param(
        1.0, Num(0.0, 1.0, lo_open=True), "exponential forgetting: before each update the belief is raised to this "
        "power and renormalised; 1 = none (the paper's update), below 1 = earlier evidence fades, so the belief "
        "follows a human who changes (docs/model.md)",
    )
    lead_weight: float = param(10.0, POSITIVE, "a: weight of an assignment to the robot among leading actions")
    eps: float = param(1e-3, Num(0.0, 1.0, lo_open=True, hi_open=True), "likelihood floor")
    empty_lead: float = param(0.95, PROB, "likelihood factor of an assignment with an empty history")
    empty_assign_informative: bool = param(
        True, BOOL, "whether an assignment to the robot seen with an empty history moves the belief (the study "
        "robot: yes, by empty_lead); false: an empty history gives a flat likelihood (2022 reference)",
    )
    wrong_assign_class: str = param(
        "assign", OneOf(("assign", "other")), "follow class of a wrong-color assignment to the robot: assign "
        "(F1, a leading action) or other (F3, as the 2022 reference code codes it)",
    )
    error_observed_at: str = param(
        "placement", OneOf(("placement", "selection")), "when a human placement is judged right or wrong: at "
        "placement (the robot sees the block) or at selection (the 2022 reference knows the action's type then)",
    )
    pending_check: str = param(
        "action", OneOf(PENDING_CHECKS), "which pending assignments make an action a following observation "
        "(the learnability check): action = those pending when the human chooses it; robot = those the robot saw "
        "pending at its last decision or assignment, and those to the robot now (the 2022 robot, robot.py:405, "
        "456, 471; docs/model.md)",
    )
    sn_scale: float = param(0.1, POSITIVE, "scale of the skew-normal error kernel")
    sn_shape: float = param(0.1, FINITE, "shape (skewness) of the skew-normal error kernel")
    sn_loc_cap: float = param(1.1, FINITE, "cap on the location of the skew-normal error kernel")
    normalise_transition: bool = param(True, BOOL, "rescale each kernel row to sum to 1 (the reference code did not)")


@dataclass
class PlannerConfig:
    """Planner variant (the paper's planner, §IV-B)."""

    name: str = param("adaptive", OneOf(PLANNERS), "the planner; its beliefs (adaptive, fixed_p_f, fixed_p_e) "
                      "must be the name's: choose another with planner=NAME")
    adaptive: bool = param(True, BOOL, "update beliefs online (adaptive) or plan with fixed_p_f, fixed_p_e")
    fixed_p_f: float = param(1.0, PROB, "the non-adaptive planner's P_follow")
    fixed_p_e: float = param(0.0, PROB, "the non-adaptive planner's P_error")
    oracle: bool = param(False, BOOL, "plan with the simulated human's true current P_follow and P_error instead "
                         "of the beliefs (planner=oracle: the bound each planner's regret is measured against); "
                         "the beliefs are still updated and recorded")
    assumed_human_speed: float = param(1.2, POSITIVE, "the planner's model of every human's speed, m/s "
                                       "(the study planner's)")
    cf_factor: float = param(1.5, NONNEG, "c_f = c_v = cf_factor * (max t^r + max t^h)")
    ce_factor: float = param(2.0, NONNEG, "c_e = ce_factor * c_f")
    keep_startable: str = param(
        "no_correction", OneOf(KEEP_STARTABLE), "\"the robot keeps one startable subtask\": no_correction = only "
        "while no wrong block awaits its correction (both reference planners); always = the earlier hrcsim rule",
    )
    preassign: bool = param(True, BOOL, "assign a spot as soon as the human has taken its chain predecessor "
                            "(block in hand)")
    robot_switch: str = param(
        "cv", OneOf(ROBOT_SWITCH), "robot-side switching penalty of a spot assigned to the human: cv = c_v "
        "(the paper's planner, §IV-B); tr_pf = t_r * p_f (the 2022 reference, the 2022 allocation (planner.py:129-246))",
    )
    correction_load: bool = param(True, BOOL, "pending corrections add their return times to the robot's load")
    assign_when: str = param(
        "feasible", OneOf(ASSIGN_WHEN), "which of the human's feasible spots the robot assigns now: feasible = all "
        "of them; needed = only those the schedule starts before the robot's first action ends (+ assign_lag_s)",
    )
    assign_lag_s: float = param(0.0, NONNEG, "assign_when=needed: the margin after the robot's first action, s")
    first_action: str = param(
        "shortest", OneOf(FIRST_ACTION), "which action the robot starts now when several makespan-optimal "
        "schedules differ in it: shortest = the shortest one; human_assigned = a subtask the human assigned to "
        "the robot first, then the shortest (the study robot's serving rate, docs/model.md)",
    )
    startable_ties: str = param(
        "solver", OneOf(STARTABLE_TIES), "among allocations of equal cost and human time, who gets the spots the "
        "robot could start now: solver = whichever CP-SAT finds; robot = the robot (the human gets later spots of "
        "the chains); human = the human (the tables move with it: docs/model.md)",
    )
    keep_one_assigned: str = param(
        "include", OneOf(KEEP_ONE_ASSIGNED), "the set U the robot keeps one startable subtask of: include = "
        "every startable spot, those assigned to the human too; fallback = without the spots assigned to the "
        "human unless U holds no other (the 2022 code, planner.py:141-147, 207-213; sim2022's default)",
    )
    schedule_lags: str = param(
        "none", OneOf(SCHEDULE_LAGS), "the scheduling model's timing rules: none = a placement may start as soon "
        "as its bounds allow; code2022 = the 2022 scheduler's: the human starts no earlier than 3 s from now, a "
        "newly assigned subtask no earlier than 4 s after its chain predecessor starts (a 2 s assignment that "
        "itself starts 2 s after it; docs/model.md)",
    )
    fixed_allocation: str = param(
        "spec", OneOf(FIXED_ALLOCATION), "the allocation of a non-adaptive planner: spec = the paper's allocation costs (§IV-B) with the "
        "fixed p_f, p_e; reference = the 2022 code's non-adaptive block (t_h; t_r (1 + x_human); its error term "
        "times a literal 0, so nonadaptive_e0 and nonadaptive_e035 plan alike); reference_pe = that block with "
        "its error term p_e c_e at the planner's fixed p_e (0 or 0.35, as the paper describes the two planners)",
    )


@dataclass
class SolverConfig:
    """CP-SAT settings and the host-side decision pool."""

    time_limit_s: float = param(2.0, POSITIVE, "wall-clock backstop per solve, s")
    deterministic_limit: float = param(1.0, POSITIVE, "per-solve limit in CP-SAT deterministic time: repeats exactly")
    seed: int = param(0, Int(0), "CP-SAT's random_seed (a 32-bit signed integer)")
    num_search_workers: int = param(1, Int(1), "CP-SAT search threads per solve")
    presolve: bool = param(False, BOOL, "CP-SAT presolve: off is faster on these small models (benchmarks/README.md)")
    cost_scale: int = param(100, Int(1, MAX_COST_SCALE), "costs and durations are integers in units of "
                            "1/cost_scale s")
    max_retries: int = param(5, Int(0), "no-good re-allocations before the greedy fallback")
    processes: int = param(0, Int(0), "worker processes for a batch of decisions; 0 = one per core")
    threads: bool = param(False, BOOL, "plan a batch in that many threads of this process instead of worker "
                          "processes (CP-SAT releases the GIL while it searches); the same plans")
    min_batch_for_pool: int = param(64, Int(0), "fewer pending decisions than this are solved in-process")
    cache: bool = param(True, BOOL, "reuse the plan of a decision seen before (exact)")
    build: str = param("proto", OneOf(BUILDS),
                       "how the CP-SAT models are written: proto = straight into the CpModelProto (fast); "
                       "reference = through cp_model's modelling layer; the same models either way")
    schedule_memo: bool = param(True, BOOL, "reuse a schedule across decisions that differ only in beliefs (exact)")
    allocation: str = param("items", OneOf(ALLOCATIONS),
                            "the allocation model: items = one boolean per remaining subtask; classes = one count "
                            "per class of subtasks alike in costs, time and who may do them (the same optimum, "
                            "faster; needs planner.startable_ties robot or human)")
    max_fallback_share: float = param(
        0.0, Num(0.0, 1.0, noun="a share"),
        "share of a run's decisions that may get the greedy fallback plan (no CP-SAT plan in the limits) before "
        "the run counts as degraded and fails after writing (hrcsim.run.health); 0: none may, 1: any",
    )


@dataclass
class DynamicsConfig:
    """Which dynamics backend advances the episodes (docs/mjx.md)."""

    name: str = param("event", OneOf(("event", "mjx")), "the backend: event = closed-form action times; "
                      "mjx = both agents stepped in the MuJoCo/MJX room")
    duration_noise: float = param(0.0, NONNEG, "relative sd of human/robot durations (event: whole actions; "
                                  "mjx: the dwells)")
    kinematics: str = param("room", OneOf(KINEMATICS), "event: room = travel transients and red-light zone of the "
                            "MJX room in closed form; nominal = the planner's times (mjx: room only)")
    control_period_s: float = param(
        0.05, Num(0.0, MAX_CONTROL_PERIOD_S, lo_open=True),
        "mjx only (docs/mjx.md): one control and one MJX step per period; every timer is a whole period, s",
    )
    robot_speed_mps: float = param(0.4, Num(0.0, MAX_ROBOT_SPEED_MPS, lo_open=True),
                                   "robot base speed cap, m/s (study planner: 20 s more for 8 m more)")
    red_light_zone_m: float = param(1.0, POSITIVE, "red light while the busy robot is this close to its SA stand "
                                    "point, m")
    steps_per_iteration: int = param(16, Int(1), "physics operations per burst of the round loop (speed only)")


@dataclass
class EpisodeConfig:
    """Per-episode limits and the sizes of its records."""

    timeout_s: float = param(3 * 3600.0, POSITIVE, "sim-time cap of an episode, s")
    max_decisions: int = param(128, Int(1, MAX_RECORD_ROWS), "length of the per-episode belief trajectory record")
    max_events: int = param(4096, Int(1), "safety cap on events per episode before it is marked stuck")
    log_actions: int = param(256, Int(1, MAX_RECORD_ROWS), "rows of the per-episode action log (timeline, Gantt chart)")
    max_unfinished_share: float = param(
        UNFINISHED_SHARE, Num(0.0, 1.0, noun="a share"),
        "share of a cell's episodes that may end timeout or stuck before the cell is degraded (their counts and "
        "makespans stop at the cap, so the cell's means no longer describe finished tasks); 1: any may")


@dataclass
class PopulationConfig:
    """Where the humans come from: one behaviour (``cell``) or fitted to the real study (``study``)."""

    kind: str = param("cell", OneOf(("cell", "study")), "cell: every human as the human group says; study: "
                      "humans fitted to the real study's sessions, per pattern")
    data: str = param("", PathTo("folder", empty="$HRCSIM_STUDY_DIR or ../shared/study/dev"),
                      "the study folder for kind=study")
    patterns: list = param(["B", "C", "D"], ListOf(Text("a pattern of scenario.patterns_file", ("Z",)), 1),
                           "kind=study: the patterns simulated, N humans each")
    assign_logit_shift: float = param(0.0, FINITE, "kind=study: added to the logit of every fitted assignment "
                                      "rate (calibrated by simulation, docs/study.md); 0: the rates as measured")
    follow_logit_shift: float = param(0.0, FINITE, "kind=study: added to the logit of every fitted p_follow "
                                      "(calibrated by simulation, docs/study.md); 0: as measured")
    start_delay: bool = param(False, BOOL, "kind=study: each simulated human makes its first decision as long "
                              "after the start as its real session's human did (fit.session_rates start_delay_s); "
                              "false: at t = 0 (the paper's algorithm, §III-D)")
    think_time: bool = param(False, BOOL, "kind=study: each simulated human chooses an own placement no sooner "
                             "than its real session's think time (fit.session_rates think_s) after its previous "
                             "action ended, free meanwhile; false: at once (the paper's synthetic human, §VI); event dynamics only")
    held_out_folds: Optional[int] = param(None, Maybe(Int(2, MAX_FOLDS), "no held-out check"),
                                          "kind=study: also check on k held-out folds of the participants "
                                          "(fold = index mod k by id): humans fitted and the shift calibrated "
                                          "on the other folds, compared with the fold's own sessions")


@dataclass
class StudyConfig:
    """The grid of the paper's simulation study (the paper's Tables III-IV, §VI)."""

    p_follow: list = param([0.3, 0.6, 0.9], ListOf(PROB, 1), "hrcsim study: the P_follow levels")
    p_error: list = param([0.1, 0.4, 0.8], ListOf(PROB, 1), "hrcsim study: the P_error levels")
    planners: list = param(["nonadaptive_e0", "nonadaptive_e035", "adaptive"], ListOf(OneOf(PLANNERS), 1),
                           "hrcsim study: the planners")


@dataclass
class RenderConfig:
    """Pictures of one episode written by ``hrcsim render`` (docs/render.md)."""

    frame_period_s: float = param(2.0, POSITIVE, "sim time between frames, s (rounded up to whole model steps)")
    max_frames: int = param(400, Int(1, RENDER_MAX_FRAMES), "at most this many frames; a longer episode gets a "
                            "longer period")
    t_end_s: Optional[float] = param(None, Maybe(POSITIVE, "the whole episode"), "render up to this sim time, s")
    height: int = param(560, Int(*RENDER_HEIGHT_PX), "pixels of the room view (the frame is at least as tall; "
                        "its width follows)")
    fps: float = param(10.0, Num(0.0, RENDER_MAX_FPS, lo_open=True), "playback rate of room.gif, frames per second")
    frames: bool = param(True, BOOL, "write frames/frame_NNNN.png")
    gif: bool = param(True, BOOL, "write room.gif")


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
    n_humans: int = param(200, Int(1, MAX_N_HUMANS), "synthetic humans (episodes) per cell; population=study: "
                          "per pattern")
    seed: int = param(0, Int(0, UINT32_MAX), "the run's PRNG seed: episode i draws from fold_in(seed, i)")
    batch_size: int = param(4096, Int(1, MAX_BATCH_SIZE), "episodes advanced together; results do not depend on it")
    devices: str = param("all", Matches(r"all|[1-9][0-9]*", "'all' or an integer >= 1 (JAX devices to split "
                                        "each batch over)", ("two", "0")),
                         "JAX devices each batch is split over (docs/performance.md)")
    episode_index: int = param(0, Int(0, UINT32_MAX), "the episode hrcsim render shows (its PRNG stream)")
    # A cell too large for one worker runs as k shards (hrcsim run shard=i/k, one per worker) whose
    # folders ``hrcsim merge`` joins into the folder the unsharded run would write (docs/study.md).
    shard: Optional[str] = param(None, Maybe(ShardOf(), "the whole cell"),
                                 "run only part i of k of the cell's episodes (merge with hrcsim merge)")
    out: Optional[str] = param(None, Maybe(PathTo("folder", exists=False), "Hydra's run folder"),
                               "the folder the results are written to")
    quiet: bool = param(False, BOOL, "no progress bars; without it they are drawn on stderr when stdout "
                              "is a terminal, else one line a minute after a phase's first minute")
    # Replace an out= folder that holds the finished results of another config (or command);
    # without it such a folder is refused, naming what differs (docs/study.md, "Output folders").
    # --force on the command line is the same. It changes no result: not in a cell's config hash.
    overwrite: bool = param(False, BOOL, "replace an out= folder holding the results of another config "
                            "(--force): refused otherwise")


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
