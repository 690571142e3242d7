"""Sweep files and their cells: what ``hrcsim sweep FILE`` runs (the driver is ``hrcsim.app.sweep``).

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
default; ``hydra/launcher=local`` for local joblib processes; ``ray_cluster``,
``slurm`` and ``submitit_local`` with the ``[ray]`` / ``[slurm]`` extras, see
``docs/study.md``).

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

import math
import re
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
NOT_NAMED = {"out", "quiet", "overwrite", "batch_size", "devices", "solver.processes", "solver.min_batch_for_pool", "solver.build", "solver.threads"}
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


# --- sweep files -----------------------------------------------------------------------------


def hydra_value(v) -> str:
    """A YAML value as the value part of a Hydra override."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, dict):
        return "{" + ",".join(f"{k}:{hydra_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(hydra_value(x) for x in v) + "]"
    s = str(v)
    if re.fullmatch(r"[A-Za-z0-9_.+\-/:]*", s) and s:
        return s
    return "'" + s.replace("\\", "\\\\").replace("'", "\\'") + "'"


def _sweep_override(key: str, v) -> str:
    if isinstance(v, (list, tuple)):
        if not v:
            raise SweepError(f"{key}: an empty list sweeps nothing")
        return f"{key}=" + ",".join(hydra_value(x) for x in v)
    if isinstance(v, str):
        return f"{key}={v}"  # Hydra's own syntax: 0.1,0.4 or range(...) or one value
    return f"{key}={hydra_value(v)}"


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


# Keys that belong to the command line, never to a shared file: where the sweep writes, and
# whether it may replace another config's results.
COMMAND_LINE_KEYS = ("out", "overwrite", "hydra.sweep.dir")


def _keys_of(overrides: list[str]) -> set[str]:
    return set(override_values(overrides))


def load_spec(path, trusted: bool = False) -> Spec:
    """The sweep file at ``path``, checked: its keys, its values' form, and what it may do.

    Without ``trusted`` an override that would run code or write outside ``out=`` is refused
    (``hrcsim.trust``); ``out``/``overwrite`` are refused in any file (they are the command line's),
    and so is a key swept both under ``params`` and in a grid (one of the two would be lost).
    """
    import yaml

    from hrcsim import trust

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
    if not raw.get("params") and not raw.get("grids"):
        raise SweepError(f"{path}: sweeps nothing; give the keys to sweep under params: (or grids:), "
                         f"e.g. params: {{human.p_error: [0.1, 0.8]}}")
    ov = raw.get("overrides")
    if isinstance(ov, list):
        fixed = [str(o) for o in ov]
    else:
        fixed = [f"{k}={hydra_value(v)}" for k, v in _mapping(f"{path}: overrides", ov).items()]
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
            both = sorted(set(g) & _keys_of(params))
            if both:
                raise SweepError(f"{path}: grids[{i}] and params both set {', '.join(both)}; the grid's values "
                                 "would be lost: give each key in one place")
            grids.append([_sweep_override(k, v) for k, v in g.items()] + params)
    every = fixed + [o for g in grids for o in g]
    own = sorted(_keys_of(every) & set(COMMAND_LINE_KEYS))
    if own:
        raise SweepError(f"{path}: {', '.join(own)} cannot be set in a sweep file: where a sweep writes and "
                         "whether it replaces results are the command line's (out=DIR, --force)")
    if not trusted:
        trust.refuse_untrusted(every, f"sweep file {path}")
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


def check_jobs(jobs: list[list[str]], varying: list[str] | None = None) -> list[tuple[list[str], object, object]]:
    """Every job's config composed and checked before any job runs: ``(job, composed, typed)`` each.

    ``jobs``: the override lists of the jobs (``expand``'s), Hydra's own overrides included.
    Raises SweepError naming each problem once, with the cells that have it; a multirun of
    ``hrcsim run -m`` is checked the same way (``hrcsim.app.configs.precheck``).
    """
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from hrcsim import config, validate

    config.register()
    varying = _varying(jobs) if varying is None else varying
    out = []
    errors: dict[str, list[str]] = {}  # message -> the cells that have it
    with initialize_config_dir(config_dir=config.conf_dir(), version_base="1.3"):
        compose_job = _Composer()
        hydra_ov = [o for o in jobs[0] if _is_hydra(o)]
        if hydra_ov:
            try:
                compose(config_name="config", overrides=hydra_ov, return_hydra_config=True)
            except (HydraException, OmegaConfBaseException) as exc:
                msg = str(validate.from_hydra(exc, hydra_ov))
                if "hydra/launcher" in msg:
                    msg += ("\n(the slurm, submitit_local and ray_cluster launchers need their Hydra plugins: "
                            "pip install .[slurm] / .[ray]; see docs/study.md)")
                raise SweepError(f"invalid Hydra override: {msg}") from None
        for job in jobs:
            task_ov = [o for o in job if not _is_hydra(o)]
            where = " ".join(o for o in task_ov if override_values([o]).keys() & set(varying)) or "every cell"
            try:
                cfg = compose_job(task_ov)
                obj = validate.typed(cfg, task_ov)
            except validate.ConfigError as exc:
                errors.setdefault(str(exc), []).append(where)
                continue
            except (HydraException, OmegaConfBaseException) as exc:
                errors.setdefault(str(validate.from_hydra(exc, task_ov)), []).append(where)
                continue
            out.append((job, cfg, obj))
    if errors:
        parts = []
        for msg, where in errors.items():
            n, total = len(where), len(jobs)
            if n == total:
                parts.append(msg + ("\n  (every cell)" if n > 1 else ""))
            elif n == 1:
                parts.append(f"{msg}\n  (cell: {where[0]})")
            else:
                parts.append(f"{msg}\n  ({n} of {total} cells, e.g. {where[0]})")
        raise SweepError("\n".join(parts))
    return out


def expand_checked(overrides: list[str]) -> list[list[str]]:
    """``expand``, with an override Hydra cannot read said as a ``SweepError``."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from hrcsim import validate

    try:
        return expand(overrides)
    except (HydraException, OmegaConfBaseException) as exc:
        raise SweepError(str(validate.from_hydra(exc, overrides))) from None


def merge_repeats(overrides: list[str]) -> tuple[list[str], list[str]]:
    """The overrides with every value a sweep lists twice (``0.3,0.30``, ``seed=0,1,0``) listed once, and
    a note per merged key: two jobs of one cell would fight over its folder."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import ChoiceSweep

    out, notes = [], []
    for text, o in zip(overrides, OverridesParser.create().parse_overrides(overrides=overrides)):
        v = o.value() if o.is_sweep_override() else None
        if not isinstance(v, ChoiceSweep) or getattr(v, "simple_form", True) is False:
            out.append(text)
            continue
        once = []
        for x in v.list:
            if not any(type(x) is type(y) and x == y for y in once):
                once.append(x)
        if len(once) == len(v.list):
            out.append(text)
            continue
        notes.append(f"{o.get_key_element()}: {len(v.list)} values name {len(once)} cell{'s' if len(once) > 1 else ''}; each is run once")
        out.append(f"{o.get_key_element()}=" + ",".join(hydra_value(x) for x in once))
    return out, notes


def plan(spec: Spec, cli_overrides: list[str]) -> tuple[list[list[str]], list[Cell], list[str]]:
    """Per grid, the overrides of its Hydra multirun; every cell, composed and checked; the varying keys.

    A value swept twice is swept once (``merge_repeats``). Raises SweepError naming the key and what is
    allowed when any cell's config is invalid, and when two jobs would still be one cell.
    """
    from hrcsim.run import manifest

    grids = []
    for g in spec.grids:
        merged, notes = merge_repeats(spec.fixed + g + cli_overrides)
        for n in notes:
            print(f"hrcsim sweep: {n}")
        grids.append(merged)
    all_jobs = [j for g in grids for j in expand_checked(g)]
    varying = _varying(all_jobs)
    cells: list[Cell] = []
    for job, cfg, obj in check_jobs(all_jobs, varying):
        d = manifest.config_dict(cfg)
        cells.append(Cell(cell_name(obj, varying, job), job, d, manifest.config_hash(d), int(obj.n_humans)))
    seen: dict[str, Cell] = {}
    for c in cells:
        if c.name in seen and seen[c.name].config_hash != c.config_hash:
            raise SweepError(
                f"two different cells would share the folder {c.name!r}:\n  {' '.join(seen[c.name].overrides)}\n"
                f"  {' '.join(c.overrides)}"
            )
        if c.name in seen:
            raise SweepError(f"two jobs of the sweep are one cell ({c.name}), and would write its folder at once:\n"
                             f"  {' '.join(seen[c.name].overrides)}\n  {' '.join(c.overrides)}\n  give each cell once "
                             "(two grids, or a grid and params, that list the same values)")
        seen[c.name] = c
    return grids, list(seen.values()), varying
