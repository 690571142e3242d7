"""Shared pieces of the benchmarks: configs, populations, an instrumented pool, decision files.

Nothing here changes hrcsim: the per-decision solve times and the recorded
decision instances come from a ``DecisionPool`` subclass that
``instrumented()`` puts in the place of the one ``hrcsim.run.simulate.build``
creates, for the duration of a ``with`` block.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hrcsim.planning import planner as planner_mod
from hrcsim.planning import pool as pool_mod

REPO = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).resolve().parent / "results"
MID_CELL = "0.6,0.4,adaptive"  # p_follow,p_error,planner of the single-cell population


# --------------------------------------------------------------------------- configs


def compose(*overrides: str):
    """A typed, validated run config from ``conf/`` with Hydra overrides (as ``hrcsim run`` gets it)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    from hrcsim import config, validate

    config.register()
    with initialize_config_dir(config_dir=config.conf_dir(), version_base="1.3"):
        cfg = hydra_compose(config_name="config", overrides=list(overrides))
    obj = OmegaConf.to_object(cfg)
    validate.check(obj)
    return obj


def dynamics_options() -> list[str]:
    """Backend names the config group ``dynamics`` offers (one yaml file each)."""
    from hrcsim import config

    return sorted(p.stem for p in (Path(config.conf_dir()) / "dynamics").glob("*.yaml"))


def compose_or_exit(*overrides: str):
    """``compose``, or exit 2 with the first line of Hydra's or the validator's message."""
    import sys

    from hydra.errors import HydraException

    from hrcsim.errors import UserError

    try:
        return compose(*overrides)
    except (HydraException, UserError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"benchmarks: {msg}\n  dynamics backends in conf/dynamics: {dynamics_options()}", file=sys.stderr)
        sys.exit(2)


def cell_overrides(kind: str, cell: str = MID_CELL) -> list[str]:
    """The overrides that make ``cell`` ("p_follow,p_error,planner") the config's cell (population ``cell`` only)."""
    if kind != "cell":
        return []
    pf, pe, name = cell.split(",")
    return [f"human.p_follow={pf}", f"human.p_error={pe}", f"planner={name}"]


def population(cfg, kind: str, n: int):
    """(cells, humans per cell) of about ``n`` episodes.

    ``study``: the paper's 27 cells (3 p_follow x 3 p_error x 3 planners),
    max(1, n // 27) humans each (never more episodes than asked, so a size
    equal to the batch size fills one batch instead of padding a second one);
    ``cell``: the config's own cell (``cell_overrides`` picks it), ``n`` humans.
    """
    from hrcsim.run import population as pop
    from hrcsim.paper import cells as study

    if kind == "study":
        planners = {name: compose(f"planner={name}").planner for name in cfg.study.planners}
        cells = study.cells(cfg.study, planners, cfg.human)
        return cells, max(1, int(n) // len(cells))
    if kind == "cell":
        return [pop.cell_from_config(cfg.human, cfg.planner)], int(n)
    raise ValueError(f"population {kind!r}: allowed: study, cell")


# --------------------------------------------------------------------------- instrumented pool


class BenchPool(pool_mod.DecisionPool):
    """A DecisionPool that keeps each fresh solve's time and, optionally, every decision it saw."""

    record = False  # set by instrumented()

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.fresh_solve_s: list[float] = []
        self.n_decisions = 0
        self.n_hits = 0
        self.n_calls = 0
        self.decisions: list[planner_mod.Decision] = []
        self.plans: list[planner_mod.Plan] = []
        self.hit_flags: list[bool] = []
        self.round_of: list[int] = []

    def plan(self, ds):
        plans, hit = super().plan(ds)
        for p, h in zip(plans, hit):
            if not h:
                self.fresh_solve_s.append(float(p.solve_s))
        self.n_decisions += len(ds)
        self.n_hits += int(np.sum(hit))
        if self.record:
            self.decisions.extend(ds)
            self.plans.extend(plans)
            self.hit_flags.extend(bool(h) for h in hit)
            self.round_of.extend([self.n_calls] * len(ds))
        self.n_calls += 1
        return plans, hit


@contextlib.contextmanager
def instrumented(record: bool = False):
    """Within the block, ``hrcsim.run.simulate`` builds BenchPools; yields the list of pools built."""
    from hrcsim.run import simulate

    # Each measured run starts as in a fresh process: an empty plan store and fresh
    # workers (pools share plans and workers, with their schedule memos, across the runs
    # of a process: hrcsim.planning.pool.shared_plans, shared_executor). Spawning is then in the run.
    pool_mod.clear_shared_plans()
    pool_mod.shutdown_executors()
    built: list[BenchPool] = []

    class _Pool(BenchPool):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            built.append(self)

    _Pool.record = record
    saved = simulate.DecisionPool
    simulate.DecisionPool = _Pool
    try:
        yield built
    finally:
        simulate.DecisionPool = saved


# --------------------------------------------------------------------------- machine and stats


def machine() -> dict:
    import jax
    import ortools

    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = None
    return {
        "cpu_count": os.cpu_count(),
        "cpu_affinity": affinity,
        "cpu_model": _cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jax_backend": jax.default_backend(),
        "jax_devices": [str(d) for d in jax.devices()],
        "ortools": ortools.__version__,
        "load_avg": list(os.getloadavg()),
    }


_CPU_FIELDS = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")


def cpu_times() -> dict:
    """The machine-wide CPU time counters of /proc/stat (empty where there is none)."""
    try:
        first = Path("/proc/stat").read_text().splitlines()[0].split()
    except (OSError, IndexError):
        return {}
    return dict(zip(_CPU_FIELDS, (int(x) for x in first[1:9])))


def cpu_share(t0: dict, t1: dict) -> dict:
    """Shares of CPU time between two ``cpu_times()``: idle, and stolen by the hypervisor (other VMs)."""
    if not t0 or not t1:
        return {}
    d = {k: t1[k] - t0[k] for k in _CPU_FIELDS}
    total = sum(d.values()) or 1
    return {"idle": d["idle"] / total, "steal": d["steal"] / total, "user": (d["user"] + d["nice"]) / total}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def git_state() -> dict:
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    return {"commit": git("rev-parse", "HEAD"), "dirty_files": len(git("status", "--porcelain", "-uno").splitlines())}


def pick(n_total: int, limit: int, seed: int = 0) -> np.ndarray:
    """``limit`` indices of ``n_total``, drawn without replacement (all when limit <= 0), sorted."""
    if limit <= 0 or limit >= n_total:
        return np.arange(n_total)
    return np.sort(np.random.default_rng(seed).choice(n_total, limit, replace=False))


def pct(xs, q) -> float:
    xs = np.asarray(xs, float)
    return float(np.percentile(xs, q)) if xs.size else float("nan")


def write_json(path: Path, obj: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=2, sort_keys=False, default=_jsonable) + "\n")
    return path


def _jsonable(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))


def now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


# --------------------------------------------------------------------------- decision files (npz, no pickle)

_VEC = ("state", "busy", "t_h", "t_r", "robot_can", "human_can")
_SCALAR = ("human_remaining", "p_f", "p_e", "c_f", "c_v", "c_e")
_VEC_DTYPE = {"state": np.int8, "busy": np.int8, "t_h": np.float64, "t_r": np.float64, "robot_can": bool, "human_can": bool}


def decisions_to_arrays(ds: list[planner_mod.Decision]) -> dict[str, np.ndarray]:
    out = {k: np.stack([np.asarray(getattr(d, k), _VEC_DTYPE[k]) for d in ds]) for k in _VEC}
    out.update({k: np.asarray([float(getattr(d, k)) for d in ds], np.float64) for k in _SCALAR})
    return out


def arrays_to_decisions(a: dict[str, np.ndarray]) -> list[planner_mod.Decision]:
    n = len(a["p_f"])
    return [
        planner_mod.Decision(
            state=a["state"][i].astype(np.int32),
            busy=a["busy"][i].astype(np.int32),
            human_remaining=float(a["human_remaining"][i]),
            t_h=a["t_h"][i].astype(float),
            t_r=a["t_r"][i].astype(float),
            robot_can=a["robot_can"][i].astype(bool),
            human_can=a["human_can"][i].astype(bool),
            p_f=float(a["p_f"][i]),
            p_e=float(a["p_e"][i]),
            c_f=float(a["c_f"][i]),
            c_v=float(a["c_v"][i]),
            c_e=float(a["c_e"][i]),
        )
        for i in range(n)
    ]


@dataclass
class DecisionFile:
    decisions: list
    meta: dict
    extra: dict = field(default_factory=dict)  # per-decision columns recorded with them (plan, timing)


def save_decisions(path: Path, ds, meta: dict, extra: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = decisions_to_arrays(ds)
    for k, v in (extra or {}).items():
        arrays["x_" + k] = np.asarray(v)
    arrays["meta_json"] = np.asarray(json.dumps(meta, default=_jsonable))
    np.savez_compressed(path, **arrays)
    return path


def load_decisions(path: Path) -> DecisionFile:
    with np.load(path, allow_pickle=False) as z:
        a = {k: z[k] for k in z.files}
    meta = json.loads(str(a.pop("meta_json")))
    extra = {k[2:]: a.pop(k) for k in list(a) if k.startswith("x_")}
    return DecisionFile(arrays_to_decisions(a), meta, extra)
