"""``hrcsim sweep FILE [overrides]``: the cells of a sweep file through Hydra's multirun.

A sweep file (``sweeps/*.yaml``) names Hydra overrides:

    description: one line on what the sweep is for
    overrides:            # applied to every cell
      human.drift.at_fraction: 0.5
    params:               # swept: the cartesian product of these lists
      human.p_follow: [0.3, 0.6, 0.9]
      planner: [adaptive, nonadaptive_e0]
    grids:                # optional: a union of products, each combined with params
      - {human.p_follow: [0.3], human.drift.p_follow: [0.9]}
      - {human.p_follow: [0.9], human.drift.p_follow: [0.3]}

A list is swept; a scalar is one value; a string may use Hydra's own sweep
syntax (``"0.1,0.4"``, ``"range(0,5)"``). Command-line overrides win over the
file and may sweep too (``seed=0,1``). Each grid is one Hydra multirun of
``hrcsim run``'s task, so the cells go through Hydra's launcher (basic by
default; ``hydra/launcher=local`` for local joblib processes; ``slurm`` and
``ray_cluster`` where those plugins are installed, see ``docs/study.md``).

``out=DIR`` is the sweep folder (default ``results/sweeps/<file>_n<N>``). Each
cell gets a readable folder, ``pf0.3_pe0.4_adaptive`` plus a part for every
other key that varies (``_seed1``, ``_drift0.5-pf0.9``), with its Parquet files
and a ``manifest.json`` written last (``hrcsim.run.manifest``). Before anything
runs, every cell's config is composed and checked, so a misspelt key or a value
out of range fails at once. Re-running the same command skips every cell whose
manifest verifies and recomputes the others: an interrupted sweep resumes
where it stopped. Progress (cells done, episodes per second, ETA) goes to
stderr; ``DIR/sweep.json`` records the cells and the wall time.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from hrcsim.errors import UserError

RESOLVER = "hrcsim_cell"
SPEC_KEYS = ("description", "overrides", "params", "grids")
# Keys already spelt out in every cell name.
NAMED = {
    "human.p_follow", "human.p_error", "planner", "planner.name",
    "human.drift", "human.drift.at_fraction", "human.drift.p_follow", "human.drift.p_error",
}
# Keys that only say where and how the sweep runs: never part of a cell name.
NOT_NAMED = {"out", "quiet", "batch_size", "devices", "solver.processes", "solver.min_batch_for_pool"}
SWEEP_JSON = "sweep.json"


class SweepError(UserError):
    """A sweep file or a sweep command line that cannot be run."""


# --- cell names ------------------------------------------------------------------------------


def _num(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, (int, float)):
        return f"{v:.6g}"
    s = str(v)
    try:
        f = float(s)
    except ValueError:
        return s
    return f"{f:.6g}" if math.isfinite(f) and re.fullmatch(r"[-+0-9.eE]+", s) else s


def _sanitize(s: str) -> str:
    s = re.sub(r"[^A-Za-z0-9._+=-]+", "-", s).strip("-.")
    return s or "cell"


def override_values(overrides) -> dict:
    """{key: value string} of ``key=value`` overrides (``+``/``++`` prefixes dropped)."""
    out = {}
    for o in overrides or ():
        o = str(o)
        if o.startswith("~") or "=" not in o:
            continue
        k, v = o.split("=", 1)
        out[k.lstrip("+")] = v
    return out


def _get(cfg, dotted):
    for k in dotted.split("."):
        cfg = cfg[k] if isinstance(cfg, dict) else getattr(cfg, k)
    return cfg


def cell_name(cfg, varying=(), overrides=(), with_planner: bool = True) -> str:
    """A cell's folder name from its config and the keys that vary across its sweep."""
    parts = [f"pf{_num(_get(cfg, 'human.p_follow'))}", f"pe{_num(_get(cfg, 'human.p_error'))}"]
    if with_planner:
        parts.append(str(_get(cfg, "planner.name")))
    at = _get(cfg, "human.drift.at_fraction")
    if at is not None:
        s = f"drift{_num(at)}"
        for k, short in (("p_follow", "pf"), ("p_error", "pe")):
            v = _get(cfg, f"human.drift.{k}")
            if v is not None:
                s += f"-{short}{_num(v)}"
        parts.append(s)
    vals = override_values(overrides)
    rest = [k for k in varying if k not in NAMED and k not in NOT_NAMED]
    lasts = [re.split(r"[./]", k)[-1] for k in rest]
    for k, last in zip(rest, lasts):
        if k not in vals:
            continue
        label = last if lasts.count(last) == 1 else re.sub(r"[./]", "-", k)
        parts.append(f"{label}{_num(vals[k])}")
    return _sanitize("_".join(parts))


def _resolve_cell_name(*varying, _root_):
    from omegaconf import OmegaConf

    overrides = OmegaConf.select(_root_, "hydra.overrides.task", default=None) or []
    return cell_name(_root_, [str(k) for k in varying], list(overrides))


def register_resolver() -> None:
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver(RESOLVER):
        OmegaConf.register_new_resolver(RESOLVER, _resolve_cell_name)


# Registered at import: the launcher's worker processes import this module to run task_cell,
# and they resolve hydra.sweep.subdir themselves.
register_resolver()


def task_cell(cfg) -> None:
    """The Hydra task of a sweep's cells: ``hrcsim run``'s task (skip if verified, else run)."""
    from hrcsim import cli

    cli.task_run(cfg)


# --- sweep files -----------------------------------------------------------------------------


def _hydra_value(v) -> str:
    """A YAML value as the value part of a Hydra override."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, dict):
        return "{" + ",".join(f"{k}:{_hydra_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_hydra_value(x) for x in v) + "]"
    s = str(v)
    if re.fullmatch(r"[A-Za-z0-9_.+\-/:]*", s) and s:
        return s
    return "'" + s.replace("\\", "\\\\").replace("'", "\\'") + "'"


def _sweep_override(key: str, v) -> str:
    if isinstance(v, (list, tuple)):
        if not v:
            raise SweepError(f"{key}: an empty list sweeps nothing")
        return f"{key}=" + ",".join(_hydra_value(x) for x in v)
    if isinstance(v, str):
        return f"{key}={v}"  # Hydra's own syntax: 0.1,0.4 or range(...) or one value
    return f"{key}={_hydra_value(v)}"


@dataclass
class Spec:
    path: Path
    description: str = ""
    fixed: list[str] = field(default_factory=list)
    grids: list[list[str]] = field(default_factory=list)  # each: Hydra overrides, sweeps included

    @property
    def name(self) -> str:
        return self.path.stem


def _mapping(where: str, v) -> dict:
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise SweepError(f"{where}: must be a mapping of config keys to values")
    for k in v:
        if not isinstance(k, str) or not k:
            raise SweepError(f"{where}: key {k!r} is not a config key")
    return v


def load_spec(path) -> Spec:
    import yaml

    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file {str(path)!r} not found")
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise SweepError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(raw, dict):
        raise SweepError(f"{path}: must be a mapping with keys {list(SPEC_KEYS)}")
    unknown = [k for k in raw if k not in SPEC_KEYS]
    if unknown:
        raise SweepError(f"{path}: unknown key(s) {unknown}; allowed: {list(SPEC_KEYS)}")
    ov = raw.get("overrides")
    if isinstance(ov, list):
        fixed = [str(o) for o in ov]
    else:
        fixed = [f"{k}={_hydra_value(v)}" for k, v in _mapping(f"{path}: overrides", ov).items()]
    params = [_sweep_override(k, v) for k, v in _mapping(f"{path}: params", raw.get("params")).items()]
    grids_raw = raw.get("grids")
    if grids_raw is None:
        grids = [params]
    else:
        if not isinstance(grids_raw, list) or not grids_raw:
            raise SweepError(f"{path}: grids must be a non-empty list of mappings")
        grids = []
        for i, g in enumerate(grids_raw):
            g = _mapping(f"{path}: grids[{i}]", g)
            grids.append([_sweep_override(k, v) for k, v in g.items()] + params)
    return Spec(path=path, description=str(raw.get("description") or "").strip(), fixed=fixed, grids=grids)


# --- the cells of a sweep --------------------------------------------------------------------


def _is_hydra(o: str) -> bool:
    k = o.lstrip("+~")
    return k.startswith("hydra.") or k.startswith("hydra/") or k == "hydra"


def expand(overrides: list[str]) -> list[list[str]]:
    """The jobs Hydra's basic sweeper makes of these overrides (each: a list of ``key=value``)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(overrides=overrides)
    return BasicSweeper.split_arguments(parsed, None)[0]


@dataclass
class Cell:
    name: str
    overrides: list[str]  # the job's task overrides
    config: dict
    config_hash: str
    n_humans: int


def _varying(jobs: list[list[str]]) -> list[str]:
    keys: dict[str, set] = {}
    order: list[str] = []
    vals = [override_values(j) for j in jobs]
    for v in vals:
        for k in v:
            if k not in keys:
                keys[k] = set()
                order.append(k)
    for k in order:
        keys[k] = {v.get(k) for v in vals}
    return [k for k in order if len(keys[k]) > 1 and not _is_hydra(k)]


def _compose_error(exc) -> str:
    msg = str(exc).strip()
    cause = exc.__cause__
    if cause is not None and str(cause).strip() and str(cause).strip() not in msg:
        msg += "\n  " + str(cause).strip()
    return msg


class _Composer:
    """Job configs as ``compose`` makes them, composing once per choice of config groups.

    Value overrides are applied to a copy of the composed config the way Hydra's
    config loader applies them (same checks, same messages); the config groups
    chosen (``planner=...``) need a full composition, which is cached.
    """

    def __init__(self):
        from hydra import compose

        self._compose = compose
        self._cache: dict = {}
        try:
            from hydra._internal.config_loader_impl import ConfigLoaderImpl
            from hydra.core.global_hydra import GlobalHydra

            self._apply = ConfigLoaderImpl._apply_overrides_to_config
            self._repo = GlobalHydra.instance().config_loader().repository
        except (ImportError, AttributeError):  # another Hydra: compose every job
            self._apply = self._repo = None

    def __call__(self, overrides: list[str]):
        import copy

        from hydra.core.override_parser.overrides_parser import OverridesParser

        if self._apply is None:
            return self._compose(config_name="config", overrides=overrides)
        parsed = OverridesParser.create().parse_overrides(overrides=overrides)
        groups = [o for o in parsed if o.package is not None or self._repo.group_exists(o.key_or_group)]
        values = [o for o in parsed if o not in groups]
        key = tuple(o.input_line for o in groups)
        if key not in self._cache:
            self._cache[key] = self._compose(config_name="config", overrides=list(key))
        cfg = copy.deepcopy(self._cache[key])
        self._apply(values, cfg)
        return cfg


def plan(spec: Spec, cli_overrides: list[str]) -> tuple[list[list[str]], list[Cell], list[str]]:
    """Per grid, the overrides of its Hydra multirun; every cell, composed and checked; the varying keys.

    Raises SweepError naming the key and what is allowed when any cell's config is invalid.
    """
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from hrcsim import cli, config, validate
    from hrcsim.run import manifest

    config.register()
    grids = [spec.fixed + g + cli_overrides for g in spec.grids]
    try:
        jobs_per_grid = [expand(g) for g in grids]
    except (HydraException, OmegaConfBaseException) as exc:
        raise SweepError(f"invalid override: {_compose_error(exc)}") from None
    all_jobs = [j for jobs in jobs_per_grid for j in jobs]
    varying = _varying(all_jobs)
    cells: list[Cell] = []
    errors: dict[str, list[str]] = {}  # message -> the cells that have it
    with initialize_config_dir(config_dir=cli.conf_dir(), version_base="1.3"):
        compose_job = _Composer()
        hydra_ov = [o for o in all_jobs[0] if _is_hydra(o)]
        if hydra_ov:
            try:
                compose(config_name="config", overrides=hydra_ov, return_hydra_config=True)
            except (HydraException, OmegaConfBaseException) as exc:
                msg = _compose_error(exc)
                if "hydra/launcher/" in msg:
                    msg += ("\n(the slurm and ray_cluster launchers need their Hydra plugins: "
                            "pip install hydra-submitit-launcher / hydra-ray-launcher; see docs/study.md)")
                raise SweepError(f"invalid Hydra override: {msg}") from None
        for job in all_jobs:
            task_ov = [o for o in job if not _is_hydra(o)]
            where = " ".join(o for o in task_ov if override_values([o]).keys() & set(varying)) or "every cell"
            try:
                cfg = compose_job(task_ov)
                obj = OmegaConf.to_object(cfg)
                validate.check(obj)
            except validate.ConfigError as exc:
                errors.setdefault(str(exc), []).append(where)
                continue
            except (HydraException, OmegaConfBaseException) as exc:
                errors.setdefault(f"invalid configuration: {_compose_error(exc)}", []).append(where)
                continue
            d = manifest.config_dict(cfg)
            cells.append(Cell(cell_name(obj, varying, job), job, d, manifest.config_hash(d), int(obj.n_humans)))
    if errors:
        parts = []
        for msg, where in errors.items():
            n, total = len(where), len(all_jobs)
            if n == total:
                parts.append(msg + ("\n  (every cell)" if n > 1 else ""))
            elif n == 1:
                parts.append(f"{msg}\n  (cell: {where[0]})")
            else:
                parts.append(f"{msg}\n  ({n} of {total} cells, e.g. {where[0]})")
        raise SweepError("\n".join(parts))
    seen: dict[str, Cell] = {}
    for c in cells:
        if c.name in seen and seen[c.name].config_hash != c.config_hash:
            raise SweepError(
                f"two different cells would share the folder {c.name!r}:\n  {' '.join(seen[c.name].overrides)}\n"
                f"  {' '.join(c.overrides)}"
            )
        seen[c.name] = c
    return grids, list(seen.values()), varying


# --- progress --------------------------------------------------------------------------------


def _fmt_s(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else (f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


class Progress(threading.Thread):
    """Watches the cells' manifests and prints cells done, episodes per second and an ETA."""

    def __init__(self, root: Path, cells: list[Cell], resumed: set, every_s: float = 30.0, poll_s: float = 1.0,
                 stream=None):
        super().__init__(daemon=True)
        self.root, self.cells, self.resumed = root, cells, set(resumed)
        self.every_s, self.poll_s = every_s, poll_s
        self.stream = stream or sys.stderr
        self.t0 = time.time()
        self.done: set[str] = set()
        self._halt = threading.Event()
        self._last = 0.0

    def _scan(self) -> None:
        for c in self.cells:
            if c.name in self.done or c.name in self.resumed:
                continue
            p = self.root / c.name / "manifest.json"
            try:
                if p.stat().st_mtime < self.t0 - 1:
                    continue
                m = json.loads(p.read_text())
            except (OSError, ValueError):
                continue
            if m.get("config_hash") == c.config_hash:
                self.done.add(c.name)

    def line(self) -> str:
        total = len(self.cells)
        n_done = len(self.done) + len(self.resumed)
        eps = sum(c.n_humans for c in self.cells if c.name in self.done)
        left = sum(c.n_humans for c in self.cells if c.name not in self.done and c.name not in self.resumed)
        dt = time.time() - self.t0
        rate = eps / dt if dt > 0 else 0.0
        eta = left / rate if rate > 0 else float("nan") if left else 0.0
        return (
            f"[sweep] cells {n_done}/{total} done ({len(self.done)} computed, {len(self.resumed)} resumed), "
            f"{eps} episodes in {_fmt_s(dt)}, {rate:.2f} episodes/s, ETA {_fmt_s(eta)}"
        )

    def tick(self, force: bool = False) -> None:
        before = len(self.done)
        self._scan()
        now = time.time()
        if force or len(self.done) != before or now - self._last >= self.every_s:
            self._last = now
            print(self.line(), file=self.stream, flush=True)

    def run(self) -> None:
        while not self._halt.wait(self.poll_s):
            self.tick()

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=5)
        self._scan()


# --- the command -----------------------------------------------------------------------------


USAGE = """usage: hrcsim sweep FILE [out=DIR] [--dry-run] [hydra overrides]

  FILE        a sweep file, e.g. sweeps/paper_tables.yaml
  out=DIR     the sweep folder (default results/sweeps/<file>_n<N>); re-run to resume
  --dry-run   list the cells, which are done, and the Hydra multiruns; run nothing
  overrides   key=value for every cell (key=a,b sweeps); hydra/launcher=local for
              local joblib processes (hydra.launcher.n_jobs=K)
"""


def _write_json(path: Path, d: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(d, indent=1, default=str) + "\n")
    os.replace(tmp, path)


def _launch(overrides: list[str]) -> None:
    """One Hydra multirun of ``task_cell`` with these overrides, in this process."""
    import hydra
    from hydra.core.global_hydra import GlobalHydra

    from hrcsim import cli

    GlobalHydra.instance().clear()
    argv = sys.argv
    sys.argv = ["hrcsim sweep", "--multirun", *overrides]
    try:
        hydra.main(config_path=cli.conf_dir(), config_name="config", version_base="1.3")(task_cell)()
    finally:
        sys.argv = argv
        GlobalHydra.instance().clear()


def main(args: list[str]) -> int:
    from hrcsim import cli
    from hrcsim.run import manifest

    if not args or args[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0
    dry = "--dry-run" in args
    args = [a for a in args if a not in ("--dry-run", "-m", "--multirun")]
    file, rest = args[0], args[1:]
    if file.startswith("-") or "=" in file:
        cli._fail(f"sweep: the first argument must be a sweep file, not {file!r}\n{USAGE}")
    out = None
    overrides = []
    for o in rest:
        if o.startswith("-"):
            cli._fail(f"sweep: unknown option {o!r}\n{USAGE}")
        k = o.split("=", 1)[0].lstrip("+")
        if k in ("out", "hydra.sweep.dir"):
            out = o.split("=", 1)[1] if "=" in o else ""
        elif k == "hydra.sweep.subdir":
            cli._fail("sweep: the cell folders are named by hrcsim sweep; hydra.sweep.subdir cannot be set")
        else:
            overrides.append(o)
    try:
        spec = load_spec(file)
        grids, cells, varying = plan(spec, overrides)
    except SweepError as exc:
        cli._fail(str(exc))
    ns = sorted({c.n_humans for c in cells})
    root = Path(out) if out else Path("results") / "sweeps" / (f"{spec.name}_n{ns[0]}" if len(ns) == 1 else spec.name)
    root = root.resolve()
    done = {c.name for c in cells if manifest.verify(root / c.name, c.config_hash)}
    subdir = "${" + RESOLVER + ":" + ",".join(varying) + "}"
    extra = [f"hydra.sweep.dir={_hydra_value(str(root))}", f"hydra.sweep.subdir={subdir}"]
    print(
        f"hrcsim sweep {spec.name}: {len(cells)} cells in {len(grids)} multirun(s) -> {root}"
        + (f"; {len(done)} already done, skipped" if done else ""),
        flush=True,
    )
    if dry:
        for c in cells:
            print(f"  {'done ' if c.name in done else 'to do'}  {c.name:40s} {' '.join(c.overrides)}")
        for g in grids:
            print("  multirun: " + " ".join(g + extra))
        return 0
    root.mkdir(parents=True, exist_ok=True)
    record = {
        "sweep": spec.name,
        "file": str(Path(file).resolve()),
        "description": spec.description,
        "command": ["hrcsim", "sweep", *([file] + rest)],
        "multiruns": grids,
        "varying": varying,
        "cells": [{"name": c.name, "config_hash": c.config_hash, "overrides": c.overrides, "n_humans": c.n_humans}
                  for c in cells],
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "status": "running",
        "resumed": sorted(done),
    }
    _write_json(root / SWEEP_JSON, record)
    progress = Progress(root, cells, done)
    progress.start()
    t0 = time.time()
    status = "failed"
    try:
        for g in grids:
            _launch(g + extra)
        status = "finished"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        progress.stop()
        ok = [c.name for c in cells if manifest.verify(root / c.name, c.config_hash)]
        missing = [c.name for c in cells if c.name not in ok]
        if status == "finished" and missing:
            status = "incomplete"
        wall = time.time() - t0
        record.update(
            status=status, finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"), wall_s=round(wall, 1),
            computed=sorted(progress.done), missing=missing,
        )
        _write_json(root / SWEEP_JSON, record)
        print(progress.line(), file=sys.stderr, flush=True)
        print(
            f"hrcsim sweep {spec.name}: {status} in {_fmt_s(wall)} ({wall:.1f} s); {len(ok)}/{len(cells)} cells "
            f"verified" + (f"; missing: {', '.join(missing)}" if missing else "") + f"\n  hrcsim report {root}",
            flush=True,
        )
    return 0 if not missing else 1
