"""Collecting a sweep folder: its verified cells, their groups (cells that may share a table), the
table cells pooled from them, and the world and options their manifests record.

Every folder under the root with a ``manifest.json`` that verifies (files present, sizes and
checksums as recorded) is a cell, whatever its name; folders without one are listed and left out
(a degraded run's manifest does not verify: it is left out with what degraded it, ``hrcsim.run.health``).
Cells are grouped by their config without the keys that place them in a table (``CELL_KEYS``):
cells of one group that differ only in the seed are pooled, cells of two groups never are, and two
cells of one table cell that differ in anything but the seed (or whose manifests do not say) are an
error, never pooled (``table_cells``).

May import: ``hrcsim.run.manifest``, ``hrcsim.run.health``, ``hrcsim.paper.sweep`` (cell names),
``report.common``.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from hrcsim.paper import sweep
from hrcsim.paper.report.common import ReportError, level
from hrcsim.run import health, manifest

# Keys of a cell's config that name the cell inside its group: everything else (but the seed and the
# keys that only say how a run executes) must be equal for two cells to share a table or be pooled.
CELL_KEYS = ("human.p_follow", "human.p_error", "human.drift", "planner.name", "planner.adaptive",
             "planner.fixed_p_f", "planner.fixed_p_e", "seed")
WORLD_KEYS = ("scenario.name", "scenario.robot_time_ratio")
SHOWN_KEYS = ("dynamics.name",)  # said in every options block, default or not
# Keys that are not options of a cell's model: what names the cell, how and where it ran, and the
# sections only other commands read.
NOT_OPTIONS = (*CELL_KEYS, *WORLD_KEYS, *manifest.EXECUTION_KEYS, "n_humans", "shard")
UNRECORDED = "(not recorded)"  # world_options' entry: schema keys that some manifest does not hold
WORLD_DEFAULTS = {"scenario.name": "kitting", "scenario.robot_time_ratio": None}  # manifests from before the keys
WORLD_TEXT = {
    "kitting": "the kitting room of the user study, not the simulation world the paper's tables come from",
    "sim2022": "the paper's own simulation world, the one its Tables III and IV were computed in",
}
RATIO_KEY = "scenario.robot_time_ratio"
SLUG_CHARS = 80  # the longest folder name of a group
MISSING_SHOWN = 8  # unrecorded keys named in an options block before "and N more"


# --- cells and their collection ---------------------------------------------------------------


@dataclass
class Cell:
    """One verified cell folder: its manifest, episodes and (when written) belief trajectories."""

    name: str
    path: Path
    manifest: dict
    episodes: pd.DataFrame
    trajectories: pd.DataFrame | None
    human: str = ""  # label of the human (everything but the planner)
    drift: bool = False
    group: str = ""  # label of the cell's group (the config values it shares with its table); "" if one group
    group_key: tuple = ()

    @property
    def planner(self) -> str:
        return str(self.episodes.planner.iloc[0])

    @property
    def p_follow(self) -> float:
        return level(self.episodes.p_follow.iloc[0])

    @property
    def p_error(self) -> float:
        return level(self.episodes.p_error.iloc[0])


@dataclass
class Collection:
    """The cells of a folder, the folders left out (with the reason) and the groups of the cells."""

    root: Path
    cells: list[Cell]
    skipped: list[tuple[str, str]] = field(default_factory=list)  # (folder, reason)
    duplicates: list[tuple[str, str]] = field(default_factory=list)  # (folder, kept folder)
    sweep: dict | None = None
    groups: list = field(default_factory=list)  # [Group]: cells that may share a table


@dataclass
class Group:
    """Cells whose configs are equal but for the human, the planner and the seed (CELL_KEYS)."""

    key: tuple
    label: str  # the values that set it apart from the other groups ("" when alone)
    slug: str  # its folder under groups/ when there are several
    config: dict  # the flat group config (CELL_KEYS left out)
    cells: list
    parts: list = field(default_factory=list)  # (key, value text) of the keys that set it apart

    @property
    def world(self) -> str:
        return str(self.config.get("scenario.name"))

    @property
    def ratio(self):
        return self.config.get(RATIO_KEY)


def collect(root) -> Collection:
    """Every verified cell under ``root``; the folders left out, with the reason."""
    root = Path(root)
    if not root.is_dir():
        raise ReportError(f"{root}: not a folder")
    found, skipped = [], []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith(".") and d != "figures")
        if manifest.NAME not in filenames and "episodes.parquet" not in filenames:
            continue
        d = Path(dirpath)
        rel = str(d.relative_to(root)) or "."
        v = manifest.verify(d, same_code=False)
        if not v.ok:
            skipped.append((rel, health.degraded_reason(d) or v.reason))
            continue
        found.append((rel, d, v.manifest))
    sweep_rec = None
    sj = root / sweep.SWEEP_JSON
    if sj.exists():
        try:
            sweep_rec = json.loads(sj.read_text())
        except ValueError:
            sweep_rec = None
    if sweep_rec:
        present = {r for r, _, _ in found} | {r for r, _ in skipped}
        for c in sweep_rec.get("cells", []):
            if c.get("name") not in present:
                skipped.append((c.get("name"), "not run yet"))
    cells, seen, dups = [], {}, []
    for rel, d, m in found:
        h = m.get("config_hash")
        if h in seen:
            dups.append((rel, seen[h]))
            continue
        seen[h] = rel
        ep = pd.read_parquet(d / "episodes.parquet")
        tr = pd.read_parquet(d / "trajectories.parquet") if (d / "trajectories.parquet").exists() else None
        cells.append(Cell(rel, d, m, ep, tr))
    _label_humans(cells)
    return Collection(root, cells, skipped, dups, sweep_rec, group_cells(cells))


def _label_humans(cells: list[Cell]) -> None:
    """A readable label of each cell's human, from its config and the keys that vary."""
    jobs = [[o for o in c.manifest.get("overrides", []) if not sweep._is_hydra(o)] for c in cells]
    varying = sweep._varying(jobs) if jobs else []
    for c, job in zip(cells, jobs):
        cfg = c.manifest.get("config") or {}
        try:
            c.human = sweep.cell_name(cfg, varying, job, with_planner=False)
        except (KeyError, AttributeError, TypeError):
            c.human = f"pf{c.p_follow:g}_pe{c.p_error:g}"
        drift = ((cfg.get("human") or {}).get("drift") or {}).get("at_fraction")
        c.drift = drift is not None


# --- groups: cells that may share a table ----------------------------------------------------


def _flat(d, prefix: str = "") -> dict:
    """A nested dict as {"a.b.c": value}."""
    out = {}
    for k, v in (d or {}).items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _is_cell_key(k: str) -> bool:
    """Whether a flat key is one of CELL_KEYS or under one."""
    return any(k == c or k.startswith(c + ".") for c in CELL_KEYS)


def group_config(cfg: dict) -> dict:
    """A cell's config, flat, without the keys that name the cell in its table (CELL_KEYS) and the
    keys that only say how a run executes; the world keys filled in for manifests that predate them."""
    flat = {k: v for k, v in _flat(manifest.hashed_config(cfg or {})).items() if not _is_cell_key(k)}
    for k, v in WORLD_DEFAULTS.items():
        flat.setdefault(k, v)
    return flat


def canon(v) -> str:
    """A config value as comparable text (1 and 1.0 are one value)."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return json.dumps(float(v))
    return json.dumps(v, sort_keys=True, default=str)


def group_key(cfg: dict) -> tuple:
    """Two cells may share a table cell (be pooled) only if their keys are equal."""
    return tuple(sorted((k, canon(v)) for k, v in group_config(cfg).items()))


_MISSING = object()


def sort_value(v):
    """A sort key for config values of mixed types: missing / null first, then numbers, then text."""
    if v is _MISSING or v is None:
        return (0, 0.0, "")
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return (1, float(v), "")
    return (2, 0.0, str(v))


def group_cells(cells: list[Cell]) -> list[Group]:
    """The cells split by group key; each group labelled by the config values that set it apart."""
    by: dict = {}
    for c in cells:
        c.group_key = group_key(c.manifest.get("config") or {})
        by.setdefault(c.group_key, []).append(c)
    cfgs = {k: group_config(v[0].manifest.get("config") or {}) for k, v in by.items()}
    varying = []
    if len(by) > 1:
        keys = sorted({k for cf in cfgs.values() for k in cf})
        varying = [k for k in keys if len({canon(cf.get(k, "<absent>")) for cf in cfgs.values()}) > 1]
    lasts = [k.split(".")[-1] for k in varying]
    groups = []
    for key, members in by.items():
        cf = cfgs[key]
        parts = []
        for k, last in zip(varying, lasts):
            v = cf.get(k, _MISSING)
            parts.append((k, last if lasts.count(last) == 1 and last != "name" else k,
                          "absent" if v is _MISSING else json.dumps(v) if isinstance(v, (list, dict))
                          else value_text(v)))
        label = ", ".join(f"{name}={v}" for _, name, v in parts)
        groups.append(Group(key, label, "", cf, members, parts))
    groups.sort(key=lambda g: tuple(sort_value(g.config.get(k, _MISSING)) for k in varying))
    used: set = set()
    for i, g in enumerate(groups, 1):
        slug = sweep._sanitize(g.label.replace(", ", "_"))[:SLUG_CHARS] if g.label else "all"
        if slug in used:
            slug = f"{slug}_{i}"
        used.add(slug)
        g.slug = slug
        for c in g.cells:
            c.group = g.label
    return groups


def sub_collection(col: Collection, g: Group) -> Collection:
    """The collection of one group's cells."""
    return Collection(col.root, g.cells, col.skipped, col.duplicates, col.sweep, [g])


# --- table cells: a group's constant humans, pooled over seeds --------------------------------


def pool_key(c: Cell) -> tuple:
    """The table cell a cell belongs to: its group key (every config value but the human, the planner
    and the seed), planner, P_follow, P_error. Only cells that differ in nothing but the seed may share
    one (``table_cells`` checks it)."""
    return (c.group_key or group_key(c.manifest.get("config") or {}), c.planner, c.p_follow, c.p_error)


def seedless_config(cfg: dict) -> dict:
    """A cell's config, flat, without the seed and the keys that only say how a run executes: two cells
    may be pooled only when these are equal."""
    return {k: canon(v) for k, v in _flat(manifest.hashed_config(cfg or {})).items() if k != "seed"}


# Columns of the episode table that must agree between the folders pooled into one table cell.
POOL_SAME_COLUMNS = ("planner", "pattern", "dynamics", "p_follow", "p_error")


@dataclass(frozen=True)
class Part:
    """One folder pooled into a table cell: its name, seed and episodes."""

    name: str
    seed: object
    n: int


def _pool_conflict(cells: list) -> str | None:
    """Why the cells of one table cell may not be pooled (None when they differ only in the seed)."""
    if any(not c.manifest.get("config") for c in cells):
        bare = [c.name for c in cells if not c.manifest.get("config")]
        return f"the manifest of {', '.join(bare)} records no config, so it cannot be told whether they differ " \
               "in more than the seed"
    first = seedless_config(cells[0].manifest["config"])
    for c in cells[1:]:
        other = seedless_config(c.manifest["config"])
        diff = sorted(k for k in first.keys() | other.keys() if first.get(k) != other.get(k))
        if diff:
            return (f"{cells[0].name} and {c.name} differ in " + ", ".join(
                f"{k} ({first.get(k, 'absent')} vs {other.get(k, 'absent')})" for k in diff[:5])
                + (f" and {len(diff) - 5} more keys" if len(diff) > 5 else ""))
    for col in POOL_SAME_COLUMNS:
        vals = {tuple(sorted(map(str, c.episodes[col].unique()))) for c in cells if col in c.episodes}
        if len(vals) > 1:
            return f"their episode tables differ in {col!r} ({' vs '.join('/'.join(v) for v in sorted(vals))})"
    seeds = [str(c.manifest.get("seed")) for c in cells]
    if len(set(seeds)) < len(seeds):
        return "two of them have the same seed (" + ", ".join(f"{c.name}: {s}" for c, s in zip(cells, seeds)) + ")"
    return None


def table_cells(col) -> tuple[dict, dict]:
    """{(planner, P_follow, P_error): episodes} of one group's constant humans (cells that differ only in
    the seed pooled), and {key: [Part]} of the keys pooled from several folders (each with its seed and N).

    ``col`` is a Collection or a Group of one group; cells of several groups are never pooled: a
    collection of several groups is an error (report each of ``col.groups`` on its own), and so are two
    cells of one table cell that differ in more than the seed."""
    pools: dict = {}
    for c in col.cells:
        if c.drift:
            continue
        pools.setdefault(pool_key(c), []).append(c)
    if len({k[0] for k in pools}) > 1:
        raise ReportError("cells of several groups (configs that differ in more than the seed) cannot share a "
                          "table; report each group on its own")
    for k, v in pools.items():
        why = _pool_conflict(v) if len(v) > 1 else None
        if why:
            raise ReportError(f"{len(v)} cells fall in one table cell ({k[1]}, P_follow {k[2]:g}, P_error {k[3]:g}) "
                              f"but may not be pooled: {why}. Only cells that differ in nothing but the seed are "
                              "pooled; report the others from separate folders")
    return {k[1:]: pd.concat([c.episodes for c in v], ignore_index=True) for k, v in pools.items()}, {
        k[1:]: [Part(c.name, c.manifest.get("seed"), len(c.episodes)) for c in v] for k, v in pools.items() if len(v) > 1
    }


# --- the world and options ------------------------------------------------------------------


def world_defaults(world: str) -> dict:
    """The flat default config of a world (``scenario=<world>`` composed from the packaged configs);
    the kitting room's for a world without a config of its own."""
    if world not in _DEFAULTS:
        from hydra import compose, initialize_config_dir
        from hydra.errors import HydraException

        from hrcsim import config

        config.register()
        with initialize_config_dir(config_dir=config.conf_dir(), version_base="1.3"):
            try:
                cfg = compose(config_name="config", overrides=[f"scenario={world}"])
            except HydraException:
                cfg = compose(config_name="config")
        _DEFAULTS[world] = _flat(manifest.config_dict(cfg))
    return _DEFAULTS[world]


_DEFAULTS: dict = {}


def _is_option(key: str) -> bool:
    return not any(key == k or key.startswith(k + ".") for k in NOT_OPTIONS)


def effective_values(cells, key: str) -> list:
    """The distinct values of ``key`` over ``cells``: each cell's manifest, else its world's default."""
    out = []
    for c in cells:
        flat = _flat(c.manifest.get("config") or {})
        world = str(flat.get("scenario.name", WORLD_DEFAULTS["scenario.name"]))
        v = flat.get(key, world_defaults(world).get(key))
        if v not in out:
            out.append(v)
    return out


def world_options(cells) -> dict:
    """{key: [distinct values]} of the world keys, ``SHOWN_KEYS`` and every option whose value in some
    cell's manifest differs from the defaults of that cell's world (read from the schema's configs);
    ``UNRECORDED``: the options of the defaults that some manifest does not hold."""
    out: dict = {}
    unrecorded: set = set()
    for c in cells:
        flat = _flat(c.manifest.get("config") or {})
        world = str(flat.get("scenario.name", WORLD_DEFAULTS["scenario.name"]))
        defaults = world_defaults(world)
        keys = [*WORLD_KEYS, *SHOWN_KEYS] + [k for k in defaults if _is_option(k) and k not in SHOWN_KEYS]
        keys += [k for k in flat if k not in defaults and _is_option(k)]
        for k in keys:
            if k in flat:
                v = flat[k]
            elif k in WORLD_DEFAULTS:
                v = WORLD_DEFAULTS[k]
            else:
                unrecorded.add(k)
                continue
            if k in WORLD_KEYS or k in SHOWN_KEYS or k not in defaults or v != defaults[k]:
                vals = out.setdefault(k, [])
                if v not in vals:
                    vals.append(v)
    if unrecorded:
        out[UNRECORDED] = sorted(unrecorded)
    return out


def value_text(v) -> str:
    """A config value as the report writes it (null, true / false, numbers as in cell names)."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return str(v).lower()
    return sweep._num(v) if isinstance(v, (int, float)) else str(v)


def _vals(vs) -> str:
    """Distinct values joined with " / ", said to differ when there are several."""
    return " / ".join(value_text(v) for v in vs) + (" (differs between cells)" if len(vs) > 1 else "")


def world_block(opts: dict) -> list[str]:
    """The short "world and options" block of a table or findings file."""
    worlds = opts.get("scenario.name", ["kitting"])
    ws = "; ".join(f"`{w}`, {WORLD_TEXT.get(str(w), 'a world this report has no description of')}"
                   for w in worlds)
    ratios = opts.get(RATIO_KEY, [None])
    if ratios == [None]:
        rs = "null (the world's own robot times)"
    else:
        rs = (_vals(ratios) + " (robot times scaled so that total robot time / total human time equals it"
              + ("; null: the world's own" if None in ratios else "") + ")")
    shown = [f"`{k}={_vals(opts[k])}`" for k in SHOWN_KEYS if k in opts]
    opt = [f"`{k}={_vals(v)}`" for k, v in opts.items() if k not in (*WORLD_KEYS, *SHOWN_KEYS, UNRECORDED)]
    lines = ["**World and options** (from the cells' manifests):", "",
             f"- world (`scenario.name`): {ws}",
             f"- `scenario.robot_time_ratio`: {rs}",
             "- " + ", ".join(shown + ["options that differ from the world's defaults: "
                                       + (", ".join(opt) if opt else "none")])]
    missing = opts.get(UNRECORDED) or []
    if missing:
        named = ", ".join(f"`{k}`" for k in missing[:MISSING_SHOWN])
        more = f" and {len(missing) - MISSING_SHOWN} more" if len(missing) > MISSING_SHOWN else ""
        lines.append(f"- not in the manifests ({len(missing)} keys of the schema): {named}{more}")
    return lines + [""]


def world_sentence(opts: dict) -> str:
    """What the paper's numbers mean for these cells, by world."""
    worlds = opts.get("scenario.name", ["kitting"])
    ratios = [r for r in opts.get(RATIO_KEY, [None]) if r is not None]
    if worlds == ["sim2022"]:
        s = ("These cells ran in `sim2022`, the paper's own simulation world, so the paper's means are a "
             "direct reference for ours (paper_match.md counts how many fall inside our 15-run intervals)")
        if ratios:
            s += (f"; here, though, the robot's times are rescaled (robot_time_ratio = {_vals(ratios)}), so the "
                  "timing is ours, not necessarily the world's own")
        s += "."
    elif worlds == ["kitting"]:
        s = ("These cells ran in `kitting`, the user-study room, not the simulation world of the paper's "
             "tables: absolute numbers are not expected to agree, and the findings are read as directions.")
    else:
        s = (f"These cells ran in {_vals(worlds)}; the paper's tables come from its own simulation world "
             "(`sim2022`), so compare absolute numbers only there.")
    return s + " Tests are unpaired, as in the paper; see table3.md and table4.md for every cell."
