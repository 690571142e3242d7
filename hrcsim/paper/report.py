"""``hrcsim report DIR``: the tables, findings and figures of a sweep folder.

Every folder under DIR with a ``manifest.json`` that verifies (files present,
sizes and checksums as recorded) is a cell, whatever its name: a sweep's
readable folders and the numbered folders of ``hrcsim run -m`` alike. Folders
without a verified manifest are listed and left out.

Cells are grouped by their config without the keys that place them in a table
(the human, the planner; ``CELL_KEYS``) and the seed: a world, a time ratio, a
dynamics backend, ``n_humans`` or any other value sets a group apart. Cells of
one group that differ only in the seed are pooled; cells of two groups never
are. Written into DIR (or ``--out``) for one group, or into
``groups/<group>/`` for each of several (with an index at the top):

* ``table3.md`` / ``.tex``: mean human errors, ``table4.md`` / ``.tex``: mean
  subtasks the robot assigned to the human; per (P_follow, P_error) and
  planner, ``mean [95% CI] (N)`` beside the paper's value and the 15-run
  interval (where the mean of 15 of our episodes falls; is the paper's mean
  inside?), then the tests of each non-adaptive planner against the adaptive
  one: one-way ANOVA (the paper's test), Welch's t-test, Hedges' g, a paired
  t-test over the common random numbers (secondary), and Holm's correction;
* ``paper_match.md`` / ``.csv``: how many of the paper's 54 means fall inside
  our 15-run intervals, the cells outside, median errors and makespans;
* ``findings.md``: the world and options of the cells, the paper's qualitative
  findings, each reproduced or not, with the numbers;
* ``figures/*.png``: beliefs against normalised time by P_follow, cumulative
  subtasks assigned to the human by P_error, the per-color split of subtasks
  between the agents, the table means against the paper's, and (when the
  sweep has them) the beliefs of drifting humans.

Always at the top: ``cells.md`` and ``cells.csv`` (every cell, drifting humans
too, with its group), and, when groups differ in ``scenario.robot_time_ratio``,
``findings_by_time_ratio.md`` and ``figures/findings_by_time_ratio.png``.
"""
from __future__ import annotations

import json
import math
import os
import re
import shutil
import sys
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as sps

from hrcsim.errors import UserError
from hrcsim.run import manifest
from hrcsim import stats
from hrcsim.paper import cells as study, sweep

ALPHA = 0.05
SMALL_EFFECT = 0.2  # |g| below this is a negligible difference (Cohen's convention)
PF_LEVELS = (0.3, 0.6, 0.9)
PE_LEVELS = (0.1, 0.4, 0.8)
ADAPTIVE = "adaptive"
NONADAPTIVE = ("nonadaptive_e0", "nonadaptive_e035")
PLANNERS = (*NONADAPTIVE, ADAPTIVE)
PLANNER_LABEL = {
    "nonadaptive_e0": "non-adaptive, α_e=0",
    "nonadaptive_e035": "non-adaptive, α_e=0.35",
    "adaptive": "adaptive",
}
PLANNER_TEX = {
    "nonadaptive_e0": r"non-adaptive $\alpha_e{=}0$",
    "nonadaptive_e035": r"non-adaptive $\alpha_e{=}0.35$",
    "adaptive": "adaptive",
}
PAPER = {"n_human_errors": study.PAPER_ERRORS, "n_assigned_to_human": study.PAPER_ASSIGNED}
# Cells the paper marks significant (SPEC §10), as (planner compared with adaptive, P_follow, P_error).
PAPER_SIGNIFICANT = {
    "n_human_errors": {("nonadaptive_e0", 0.3, 0.8)},
    "n_assigned_to_human": {("nonadaptive_e0", 0.3, 0.1), ("nonadaptive_e0", 0.3, 0.4),
                            ("nonadaptive_e035", 0.3, 0.1)},
}
PAPER_N = 15
TABLES = {
    "table3": ("n_human_errors", "Table III: mean number of incorrect human actions"),
    "table4": ("n_assigned_to_human", "Table IV: mean number of subtasks the robot assigned to the human"),
}
GRID = np.linspace(0.0, 1.0, 101)
# The 15-run interval: where the mean of PAPER_N of our episodes falls (resampled with replacement).
MATCH_RESAMPLES = 10_000
MATCH_SEED = 2022  # numpy Generator seed (with a hash of the cell and metric): the report is deterministic
PAPER_ROUNDING = 0.005  # the paper's means are given to two decimals
# Keys of a cell's config that name the cell inside its group: everything else (but the seed and the
# keys that only say how a run executes) must be equal for two cells to share a table or be pooled.
CELL_KEYS = ("human.p_follow", "human.p_error", "human.drift", "planner.name", "planner.adaptive",
             "planner.fixed_p_f", "planner.fixed_p_e", "seed")
WORLD_KEYS = ("scenario.name", "scenario.robot_time_ratio")
OPTION_KEYS = ("human.policy", "scenario.release_on_selection", "human.cascade", "human.take_back",
               "scenario.sim2022.timing", "robot.plan_time_s",
               "planner.keep_startable", "planner.preassign", "planner.robot_switch", "planner.assign_when",
               "estimator.wrong_assign_class", "estimator.normalise_transition", "estimator.error_observed_at",
               "dynamics.name")
WORLD_DEFAULTS = {"scenario.name": "kitting", "scenario.robot_time_ratio": None}  # manifests from before the keys
WORLD_TEXT = {
    "kitting": "the kitting room of the user study, not the simulation world the paper's tables come from",
    "sim2022": "the paper's own simulation world, the one its Tables III and IV were computed in",
}
RATIO_KEY = "scenario.robot_time_ratio"
FINDING_SHORT = (
    "1. errors rise with P_error",
    "2. errors fall with P_follow",
    "3. leader, accurate (0.3, 0.1): non-adaptive assigns more",
    "4. leader (0.3): adaptive assigns more as P_error grows",
    "5. follower (0.9): planners alike",
)


class ReportError(UserError):
    pass


def _k(x) -> float:
    return round(float(x), 6)


# --- collecting cells ------------------------------------------------------------------------


@dataclass
class Cell:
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
        return _k(self.episodes.p_follow.iloc[0])

    @property
    def p_error(self) -> float:
        return _k(self.episodes.p_error.iloc[0])


@dataclass
class Collection:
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
            skipped.append((rel, v.reason))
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
    out = {}
    for k, v in (d or {}).items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _is_cell_key(k: str) -> bool:
    return any(k == c or k.startswith(c + ".") for c in CELL_KEYS)


def group_config(cfg: dict) -> dict:
    """A cell's config, flat, without the keys that name the cell in its table (CELL_KEYS) and the
    keys that only say how a run executes; the world keys filled in for manifests that predate them."""
    flat = {k: v for k, v in _flat(manifest.hashed_config(cfg or {})).items() if not _is_cell_key(k)}
    for k, v in WORLD_DEFAULTS.items():
        flat.setdefault(k, v)
    return flat


def _canon(v) -> str:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return json.dumps(float(v))  # 1 and 1.0 are one value
    return json.dumps(v, sort_keys=True, default=str)


def group_key(cfg: dict) -> tuple:
    """Two cells may share a table cell (be pooled) only if their keys are equal."""
    return tuple(sorted((k, _canon(v)) for k, v in group_config(cfg).items()))


_MISSING = object()


def _sort_value(v):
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
        varying = [k for k in keys if len({_canon(cf.get(k, "<absent>")) for cf in cfgs.values()}) > 1]
    lasts = [k.split(".")[-1] for k in varying]
    groups = []
    for key, members in by.items():
        cf = cfgs[key]
        parts = []
        for k, last in zip(varying, lasts):
            v = cf.get(k, _MISSING)
            parts.append((k, last if lasts.count(last) == 1 and last != "name" else k,
                          "absent" if v is _MISSING else json.dumps(v) if isinstance(v, (list, dict)) else _val(v)))
        label = ", ".join(f"{name}={v}" for _, name, v in parts)
        groups.append(Group(key, label, "", cf, members, parts))
    groups.sort(key=lambda g: tuple(_sort_value(g.config.get(k, _MISSING)) for k in varying))
    used: set = set()
    for i, g in enumerate(groups, 1):
        slug = sweep._sanitize(g.label.replace(", ", "_"))[:80] if g.label else "all"
        if slug in used:
            slug = f"{slug}_{i}"
        used.add(slug)
        g.slug = slug
        for c in g.cells:
            c.group = g.label
    return groups


def _sub(col: Collection, g: Group) -> Collection:
    """The collection of one group's cells."""
    return Collection(col.root, g.cells, col.skipped, col.duplicates, col.sweep, [g])


def world_options(cells) -> dict:
    """{key: [distinct values]} of the world keys and the options (OPTION_KEYS) in the cells' manifests;
    an option that no manifest records is left out."""
    out: dict = {}
    for c in cells:
        flat = _flat(c.manifest.get("config") or {})
        for k in (*WORLD_KEYS, *OPTION_KEYS):
            if k in flat:
                v = flat[k]
            elif k in WORLD_DEFAULTS:
                v = WORLD_DEFAULTS[k]
            else:
                continue
            vals = out.setdefault(k, [])
            if v not in vals:
                vals.append(v)
    return out


def _val(v) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return str(v).lower()
    return sweep._num(v) if isinstance(v, (int, float)) else str(v)


def _vals(vs) -> str:
    return " / ".join(_val(v) for v in vs) + (" (differs between cells)" if len(vs) > 1 else "")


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
    opt = [f"`{k}={_vals(opts[k])}`" for k in OPTION_KEYS if k in opts]
    missing = [k for k in OPTION_KEYS if k not in opts]
    lines = ["**World and options** (from the cells' manifests):", "",
             f"- world (`scenario.name`): {ws}",
             f"- `scenario.robot_time_ratio`: {rs}",
             "- options: " + (", ".join(opt) if opt else "none recorded")]
    if missing:
        lines.append("- not in the manifests: " + ", ".join(f"`{k}`" for k in missing))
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


# --- statistics ------------------------------------------------------------------------------


def hedges_g(a, b) -> float:
    """Standardised mean difference (a - b) / pooled sd, small-sample corrected."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    na, nb = len(a), len(b)
    if na < 2 or nb < 2:
        return float("nan")
    sp = math.sqrt(((na - 1) * a.var(ddof=1) + (nb - 1) * b.var(ddof=1)) / (na + nb - 2))
    diff = a.mean() - b.mean()
    if sp == 0:
        return 0.0 if diff == 0 else float("nan")
    return float((1 - 3 / (4 * (na + nb) - 9)) * diff / sp)


def compare(a, b, paired: tuple | None = None) -> dict:
    """Tests of a against b: one-way ANOVA, Welch's t, Hedges' g; paired t over matched episodes."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    out = {"n_a": len(a), "n_b": len(b), "mean_a": a.mean() if len(a) else np.nan,
           "mean_b": b.mean() if len(b) else np.nan}
    out["diff"] = out["mean_a"] - out["mean_b"]
    nan = float("nan")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if len(a) >= 2 and len(b) >= 2 and (a.var() > 0 or b.var() > 0):
            f = sps.f_oneway(a, b)
            w = sps.ttest_ind(a, b, equal_var=False)
            F, p = float(f.statistic), float(f.pvalue)
            if not math.isfinite(p) and abs(F) < 1e-9:  # equal means: F is 0 up to rounding (can be -1e-32)
                F, p = 0.0, 1.0
            out.update(F=F, p_anova=p, t=float(w.statistic), p_welch=float(w.pvalue))
        elif len(a) >= 2 and len(b) >= 2:  # both constant
            same = a[0] == b[0]
            out.update(F=0.0 if same else float("inf"), p_anova=1.0 if same else 0.0, t=0.0 if same else nan,
                       p_welch=1.0 if same else 0.0)
        else:
            out.update(F=nan, p_anova=nan, t=nan, p_welch=nan)
        out["g"] = hedges_g(a, b)
        out["p_paired"] = nan
        if paired is not None:
            pa, pb = (np.asarray(x, float) for x in paired)
            ok = np.isfinite(pa) & np.isfinite(pb)
            if ok.sum() >= 2 and np.any(pa[ok] != pb[ok]):
                out["p_paired"] = float(sps.ttest_rel(pa[ok], pb[ok]).pvalue)
            elif ok.sum() >= 2:
                out["p_paired"] = 1.0
    return out


def holm(pvals) -> np.ndarray:
    """Holm's step-down adjusted p-values (NaN kept)."""
    p = np.asarray(pvals, float)
    adj = np.full_like(p, np.nan)
    ok = np.where(np.isfinite(p))[0]
    if len(ok) == 0:
        return adj
    order = ok[np.argsort(p[ok])]
    m = len(order)
    running = 0.0
    for i, j in enumerate(order):
        running = max(running, min(1.0, (m - i) * p[j]))
        adj[j] = running
    return adj


def _paired(a: pd.DataFrame, b: pd.DataFrame, metric: str):
    """Matched episodes of two cells (same seed and episode index: common random numbers)."""
    keys = [k for k in ("seed", "episode") if k in a and k in b]
    if "episode" not in keys:
        return None
    try:
        m = a[keys + [metric]].merge(b[keys + [metric]], on=keys, suffixes=("_a", "_b"), validate="one_to_one")
    except pd.errors.MergeError:  # pooled cells that share seeds: no one-to-one pairing
        return None
    if len(m) < 2:
        return None
    return m[f"{metric}_a"].to_numpy(), m[f"{metric}_b"].to_numpy()


# --- the paper's tables ----------------------------------------------------------------------


def pool_key(c: Cell) -> tuple:
    """The table cell a cell belongs to: its group key (every config value but the human, the planner
    and the seed), planner, P_follow, P_error. Cells with equal keys differ only in the seed."""
    return (c.group_key or group_key(c.manifest.get("config") or {}), c.planner, c.p_follow, c.p_error)


def table_cells(col) -> tuple[dict, dict]:
    """{(planner, P_follow, P_error): episodes} of one group's constant humans (cells that differ only in
    the seed pooled), and {key: folders} of the keys pooled from several folders.

    ``col`` is a Collection or a Group of one group; cells of several groups are never pooled: a
    collection of several groups is an error (report each of ``col.groups`` on its own)."""
    pools: dict = {}
    for c in col.cells:
        if c.drift:
            continue
        pools.setdefault(pool_key(c), []).append(c)
    if len({k[0] for k in pools}) > 1:
        raise ReportError("cells of several groups (configs that differ in more than the seed) cannot share a "
                          "table; report each group on its own")
    return {k[1:]: pd.concat([c.episodes for c in v], ignore_index=True) for k, v in pools.items()}, {
        k[1:]: [c.name for c in v] for k, v in pools.items() if len(v) > 1
    }


def _levels(keys, i, default):
    vals = sorted({k[i] for k in keys})
    extra = [v for v in vals if v not in default]
    return [v for v in default if v in vals] + extra


def paper_value(metric: str, planner: str, pf: float, pe: float):
    v = PAPER.get(metric, {}).get((pf, pe))
    if v is None or planner not in study.PAPER_PLANNER_ORDER:
        return None
    return v[study.PAPER_PLANNER_ORDER.index(planner)]


METRIC_SHORT = {"n_human_errors": "errors", "n_assigned_to_human": "assigned"}


def run_interval(x, metric: str, planner: str, pf: float, pe: float) -> tuple[float, float]:
    """The 95% interval of the mean of PAPER_N episodes drawn with replacement from ``x``.

    The Generator's seed is MATCH_SEED with a hash of (metric, planner, P_follow, P_error), so each
    cell's interval is the same in every report, whatever other cells the folder holds."""
    tag = zlib.crc32(f"{metric}|{planner}|{pf:g}|{pe:g}".encode())
    rng = np.random.default_rng([MATCH_SEED, tag])
    return stats.resampled_mean_interval(x, PAPER_N, MATCH_RESAMPLES, rng)


def _inside(pv, lo, hi):
    if pv is None or not (math.isfinite(lo) and math.isfinite(hi)):
        return None
    return bool(lo - PAPER_ROUNDING <= pv <= hi + PAPER_ROUNDING)


def paper_match(cells: dict) -> pd.DataFrame:
    """One row per table cell: per metric our mean, the 15-run interval, the paper's mean and whether it
    falls inside; the median errors and the median makespan (the paper gives no makespans)."""
    rows = []
    keys = list(cells)
    planners = [p for p in PLANNERS if any(k[0] == p for k in keys)] + sorted({k[0] for k in keys} - set(PLANNERS))
    for pf in _levels(keys, 1, PF_LEVELS):
        for pe in _levels(keys, 2, PE_LEVELS):
            for p in planners:
                ep = cells.get((p, pf, pe))
                if ep is None:
                    continue
                r = {"planner": p, "p_follow": pf, "p_error": pe, "n": len(ep)}
                for metric, short in METRIC_SHORT.items():
                    x = ep[metric].to_numpy(float)
                    lo, hi = run_interval(x, metric, p, pf, pe)
                    pv = paper_value(metric, p, pf, pe)
                    r.update({f"{short}_mean": float(np.nanmean(x)) if np.isfinite(x).any() else np.nan,
                              f"{short}_lo15": lo, f"{short}_hi15": hi, f"{short}_paper": pv,
                              f"{short}_inside": _inside(pv, lo, hi)})
                r["errors_median"] = float(np.nanmedian(ep.n_human_errors)) if len(ep) else np.nan
                mk = ep.makespan.to_numpy(float) if "makespan" in ep else np.array([])
                r["makespan_median"] = float(np.median(mk[np.isfinite(mk)])) if np.isfinite(mk).any() else np.nan
                rows.append(r)
    return pd.DataFrame(rows)


def match_counts(match: pd.DataFrame) -> dict:
    """{short metric or "total": (paper means inside, paper means compared)}."""
    out, tin, tn = {}, 0, 0
    for short in METRIC_SHORT.values():
        v = [x for x in (match[f"{short}_inside"] if len(match) else []) if x is not None and not pd.isna(x)]
        out[short] = (int(sum(bool(x) for x in v)), len(v))
        tin, tn = tin + out[short][0], tn + out[short][1]
    out["total"] = (tin, tn)
    return out


def match_summary(match: pd.DataFrame) -> str:
    c = match_counts(match)
    n_paper = 2 * len(PAPER["n_human_errors"]) * len(study.PAPER_PLANNER_ORDER)
    s = (f"{c['total'][0]} of {c['total'][1]} paper means inside our 15-run 95% interval "
         f"(errors {c['errors'][0]} of {c['errors'][1]}, assigned {c['assigned'][0]} of {c['assigned'][1]})")
    if c["total"][1] < n_paper:
        s += f"; {n_paper - c['total'][1]} of the paper's {n_paper} means have no cell here"
    return s + "."


MATCH_NOTE = (f"15-run interval: the 2.5th to 97.5th percentile of the means of {PAPER_N} episodes (the paper's "
              f"runs per cell) drawn with replacement from the cell's episodes, {MATCH_RESAMPLES} draws, from a "
              f"numpy Generator with a fixed seed ({MATCH_SEED}, with a hash of the cell and metric), so the "
              "report is the same every time. It is where the mean of a 15-run study of our model would fall; "
              f"the paper's mean counts as inside when it is within the interval, widened by {PAPER_ROUNDING} "
              "for the paper's rounding to two decimals.")


def _iv(lo, hi, d=2) -> str:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "—"
    return f"[{lo:.{d}f}, {hi:.{d}f}]"


def _in_mark(v) -> str:
    if v is None or pd.isna(v):
        return ""
    return " ✓" if v else " ✗"


def paper_match_markdown(match: pd.DataFrame, head: str, world: list[str]) -> str:
    lines = ["# Our cells against the paper's means (Tables III and IV)", "", *world, head, "",
             f"**{match_summary(match)}**", "", MATCH_NOTE,
             "The paper reports no makespans: the median makespan has no paper value beside it.", "",
             "## Paper means outside our 15-run interval", ""]
    out_rows = []
    for _, r in match.iterrows():
        for metric, short in METRIC_SHORT.items():
            v = r[f"{short}_inside"]
            if v is not None and not pd.isna(v) and not bool(v):
                out_rows.append(f"| {r.p_follow:g} | {r.p_error:g} | {PLANNER_LABEL.get(r.planner, r.planner)} | "
                                f"{short} | {_fmt(r[f'{short}_mean'])} | {_iv(r[f'{short}_lo15'], r[f'{short}_hi15'])}"
                                f" | {r[f'{short}_paper']:g} |")
    if out_rows:
        lines += ["| P_follow | P_error | planner | metric | ours: mean | 15-run 95% | paper |",
                  "|---|---|---|---|---|---|---|", *out_rows]
    else:
        lines.append("None." if match_counts(match)["total"][1] else "No cell has a paper value.")
    lines += ["", "## Every cell", "",
              "✓ / ✗: the paper's mean inside / outside our 15-run interval.", "",
              "| P_follow | P_error | planner | N | errors: mean | 15-run 95% | paper | assigned: mean | 15-run 95% "
              "| paper | median errors | paper mean errors | median makespan, s |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for _, r in match.iterrows():
        cols = [f"{r.p_follow:g}", f"{r.p_error:g}", PLANNER_LABEL.get(r.planner, r.planner), str(int(r.n))]
        for short in METRIC_SHORT.values():
            pv = r[f"{short}_paper"]
            iv = _iv(r[f"{short}_lo15"], r[f"{short}_hi15"]) + _in_mark(r[f"{short}_inside"])
            cols += [_fmt(r[f"{short}_mean"]), iv, "—" if pv is None or pd.isna(pv) else f"{pv:g}"]
        pe_ = r["errors_paper"]
        cols += [_fmt(r.errors_median, 1), "—" if pe_ is None or pd.isna(pe_) else f"{pe_:g}",
                 _fmt(r.makespan_median, 0)]
        lines.append("| " + " | ".join(cols) + " |")
    return "\n".join(lines) + "\n"


def comparisons(cells: dict, metric: str) -> pd.DataFrame:
    """One row per (non-adaptive planner, P_follow, P_error): the tests against the adaptive planner."""
    rows = []
    keys = list(cells)
    for pf in _levels(keys, 1, PF_LEVELS):
        for pe in _levels(keys, 2, PE_LEVELS):
            b = cells.get((ADAPTIVE, pf, pe))
            for planner in NONADAPTIVE:
                a = cells.get((planner, pf, pe))
                if a is None or b is None:
                    continue
                r = compare(a[metric], b[metric], _paired(a, b, metric))
                r.update(planner=planner, p_follow=pf, p_error=pe,
                         paper_sig=(planner, pf, pe) in PAPER_SIGNIFICANT.get(metric, set()))
                pa, pb = paper_value(metric, planner, pf, pe), paper_value(metric, ADAPTIVE, pf, pe)
                r["paper_diff"] = None if pa is None or pb is None else pa - pb
                rows.append(r)
    df = pd.DataFrame(rows)
    if len(df):
        df["p_holm"] = holm(df.p_anova)
        df["sig"] = df.p_anova < ALPHA
        df["sig_holm"] = df.p_holm < ALPHA
    return df


def _fmt(x, d=2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—" if x is None or math.isnan(x) else ("∞" if x > 0 else "-∞")
    return f"{x:.{d}f}"


def _fmt_p(p) -> str:
    if p is None or not math.isfinite(p):
        return "—"
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def _mean_cell(x, d=2) -> str:
    m, lo, hi, n = stats.mean_ci(x)
    if n == 0:
        return "—"
    if n == 1:
        return f"{m:.{d}f} (1)"
    return f"{m:.{d}f} [{lo:.{d}f}, {hi:.{d}f}] ({n})"


def _mark(cmp: pd.DataFrame, planner, pf, pe) -> str:
    if not len(cmp):
        return ""
    r = cmp[(cmp.planner == planner) & (cmp.p_follow == pf) & (cmp.p_error == pe)]
    if not len(r):
        return ""
    r = r.iloc[0]
    return ("*" if r.sig else "") + ("†" if r.sig_holm else "")


def table_markdown(cells: dict, pooled: dict, metric: str, title: str, n_note: str,
                   world: list[str] | None = None) -> tuple[str, pd.DataFrame]:
    cmp = comparisons(cells, metric)
    keys = list(cells)
    planners = [p for p in PLANNERS if any(k[0] == p for k in keys)] + sorted(
        {k[0] for k in keys} - set(PLANNERS))
    short = METRIC_SHORT.get(metric)
    match = paper_match(cells)
    body, n_in, n_cmp = [], 0, 0
    for pf in _levels(keys, 1, PF_LEVELS):
        for pe in _levels(keys, 2, PE_LEVELS):
            row = [f"{pf:g}", f"{pe:g}"]
            for p in planners:
                ep = cells.get((p, pf, pe))
                ours = "—" if ep is None else _mean_cell(ep[metric]) + _mark(cmp, p, pf, pe)
                pv = paper_value(metric, p, pf, pe)
                psig = "*" if (p, pf, pe) in PAPER_SIGNIFICANT.get(metric, set()) else ""
                iv = "—"
                if ep is not None and short is not None:
                    m = match[(match.planner == p) & (match.p_follow == pf) & (match.p_error == pe)].iloc[0]
                    inside = m[f"{short}_inside"]
                    iv = _iv(m[f"{short}_lo15"], m[f"{short}_hi15"]) + _in_mark(inside)
                    if inside is not None and not pd.isna(inside):
                        n_cmp += 1
                        n_in += bool(inside)
                row += [ours, "—" if pv is None else f"{pv:g}{psig}", iv]
            body.append("| " + " | ".join(row) + " |")
    lines = [f"# {title}", "", *(world or []), n_note, "",
             f"**{n_in} of {n_cmp} paper means inside our 15-run 95% interval.**", "",
             "Each planner: ours `mean [95% CI] (N)`, the paper's value (15 runs per cell), then the 15-run "
             "interval, ✓ when the paper's mean falls inside it and ✗ when not. "
             "A non-adaptive cell is marked `*` when it differs from the adaptive planner's "
             f"(one-way ANOVA, p < {ALPHA}, the paper's test) and `†` when it still does after "
             "Holm's correction over the table's comparisons; `*` in a paper column is the paper's mark.", "",
             MATCH_NOTE, ""]
    head = ("| P_follow | P_error | " + " | ".join(f"{PLANNER_LABEL.get(p, p)} | paper | 15 runs" for p in planners)
            + " |")
    lines += [head, "|---|---|" + "---|---|---|" * len(planners), *body]
    lines += ["", f"## Tests: each non-adaptive planner against the adaptive one ({metric})", ""]
    if not len(cmp):
        lines.append("No cell has both planners: nothing to test.")
    else:
        lines += [
            "diff = non-adaptive mean − adaptive mean (ours; the paper's in brackets). ANOVA: one-way, "
            "the paper's test. Welch: unequal-variance t-test. g: Hedges' g of the difference. "
            "Paired: t-test over episodes with the same index (common random numbers; secondary). "
            "Holm: the ANOVA p-values adjusted over this table.", "",
            "| P_follow | P_error | planner | diff (paper) | ANOVA F | p | Welch t | p | Hedges' g | paired p "
            "| Holm p | ours | paper |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for _, r in cmp.iterrows():
            pd_ = "" if r.paper_diff is None or pd.isna(r.paper_diff) else f" ({r.paper_diff:+.2f})"
            sig = "significant" + (" (Holm)" if r.sig_holm else "") if r.sig else "—"
            lines.append(
                f"| {r.p_follow:g} | {r.p_error:g} | {PLANNER_LABEL[r.planner]} | {r['diff']:+.2f}{pd_} | "
                f"{_fmt(r.F)} | {_fmt_p(r.p_anova)} | {_fmt(r.t)} | {_fmt_p(r.p_welch)} | {_fmt(r.g)} | "
                f"{_fmt_p(r.p_paired)} | {_fmt_p(r.p_holm)} | {sig} | {'significant' if r.paper_sig else '—'} |"
            )
    if pooled:
        lines += ["", "Pooled cells (same config but for the seed, in several folders): "
                  + "; ".join(f"{k[0]} pf={k[1]:g} pe={k[2]:g}: {', '.join(v)}" for k, v in pooled.items())]
    return "\n".join(lines) + "\n", cmp


def _tex(s: str) -> str:
    return s.replace("_", r"\_").replace("%", r"\%").replace("&", r"\&")


def table_latex(cells: dict, cmp: pd.DataFrame, metric: str, title: str, label: str) -> str:
    keys = list(cells)
    planners = [p for p in PLANNERS if any(k[0] == p for k in keys)]
    cols = "ll" + "rl" * len(planners)
    out = [
        f"% {title}. Generated by hrcsim report; needs \\usepackage{{booktabs}}.",
        r"\begin{table}[t]", r"\centering", r"\footnotesize",
        f"\\caption{{{_tex(title)}: ours, mean [95\\% CI] (N), and the paper's value. "
        f"$^*$: one-way ANOVA against the adaptive planner, $p<{ALPHA}$; $^\\dagger$: after Holm's correction.}}",
        f"\\label{{tab:{label}}}",
        f"\\begin{{tabular}}{{{cols}}}", r"\toprule",
        " & & " + " & ".join(f"\\multicolumn{{2}}{{c}}{{{PLANNER_TEX.get(p, _tex(p))}}}" for p in planners) + r" \\",
        "".join(f"\\cmidrule(lr){{{3 + 2 * i}-{4 + 2 * i}}}" for i in range(len(planners))),
        r"$P_\mathrm{follow}$ & $P_\mathrm{error}$ & " + " & ".join("ours & paper" for _ in planners) + r" \\",
        r"\midrule",
    ]
    for pf in _levels(keys, 1, PF_LEVELS):
        for pe in _levels(keys, 2, PE_LEVELS):
            row = [f"{pf:g}", f"{pe:g}"]
            for p in planners:
                ep = cells.get((p, pf, pe))
                if ep is None:
                    ours = "--"
                else:
                    m, lo, hi, n = stats.mean_ci(ep[metric])
                    mk = _mark(cmp, p, pf, pe).replace("*", "*").replace("†", r"\dagger")
                    ours = f"{m:.2f} [{lo:.2f}, {hi:.2f}] ({n})" + (f"$^{{{mk}}}$" if mk else "")
                pv = paper_value(metric, p, pf, pe)
                psig = "$^*$" if (p, pf, pe) in PAPER_SIGNIFICANT.get(metric, set()) else ""
                row += [ours, "--" if pv is None else f"{pv:g}{psig}"]
            out.append(" & ".join(row) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]
    if len(cmp):
        out += [
            f"% Tests ({metric}): non-adaptive vs adaptive.",
            r"\begin{table}[t]", r"\centering", r"\footnotesize",
            f"\\caption{{{_tex(title)}: each non-adaptive planner against the adaptive one. "
            r"diff: non-adaptive $-$ adaptive (paper's in brackets); one-way ANOVA; Welch's $t$; Hedges' $g$; "
            r"Holm-adjusted ANOVA $p$.}",
            f"\\label{{tab:{label}-tests}}",
            r"\begin{tabular}{lllrrrrrrr}", r"\toprule",
            r"$P_\mathrm{follow}$ & $P_\mathrm{error}$ & planner & diff & $F$ & $p$ & $t$ & $p$ & $g$ & $p_\mathrm{Holm}$ \\",
            r"\midrule",
        ]
        for _, r in cmp.iterrows():
            pdf = "" if r.paper_diff is None or pd.isna(r.paper_diff) else f" ({r.paper_diff:+.2f})"
            out.append(
                f"{r.p_follow:g} & {r.p_error:g} & {PLANNER_TEX[r.planner]} & {r['diff']:+.2f}{pdf} & {_fmt(r.F)} & "
                f"{_fmt_p(r.p_anova)} & {_fmt(r.t)} & {_fmt_p(r.p_welch)} & {_fmt(r.g)} & {_fmt_p(r.p_holm)} \\\\"
                .replace("<", "$<$").replace("—", "--")
            )
        out += [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]
    return "\n".join(out)


# --- findings --------------------------------------------------------------------------------


def _m(cells, key, metric):
    ep = cells.get(key)
    return None if ep is None else float(np.nanmean(ep[metric]))


def _seq(vals) -> str:
    return " → ".join("—" if v is None else f"{v:.2f}" for v in vals)


def _verdict(ok) -> str:
    return {True: "**Reproduced**", False: "**Not reproduced**", None: "**Not testable**"}[ok]


def findings(cells: dict, cmp_err: pd.DataFrame, cmp_asg: pd.DataFrame) -> list[tuple[bool | None, str]]:
    """The paper's qualitative findings (SPEC §10), each (reproduced?, text with the numbers)."""
    out = []
    planners = [p for p in PLANNERS if any(k[0] == p for k in cells)]
    E, A = "n_human_errors", "n_assigned_to_human"

    # 1. errors rise with P_error
    rows, ok = [], True
    testable = False
    for p in planners:
        parts = []
        for pf in PF_LEVELS:
            v = [x for x in (_m(cells, (p, pf, pe), E) for pe in PE_LEVELS) if x is not None]
            if len(v) < 2:
                continue
            testable = True
            mono = all(x < y for x, y in zip(v, v[1:]))
            ok &= mono
            parts.append(f"P_follow {pf:g}: {_seq(v)}" + ("" if mono else " (not monotone)"))
        if parts:
            rows.append(f"{PLANNER_LABEL[p]}: " + "; ".join(parts))
    out.append((ok if testable else None,
                "Human errors rise with P_error (mean errors at P_error 0.1 → 0.4 → 0.8, every planner and "
                "P_follow). Ours: " + (" | ".join(rows) if rows else "cells missing") +
                ". Paper, adaptive: " + "; ".join(
                    f"P_follow {pf:g}: {_seq([study.PAPER_ERRORS[(pf, pe)][2] for pe in PE_LEVELS])}"
                    for pf in PF_LEVELS) + "."))

    # 2. errors fall with P_follow
    rows, ok, testable = [], True, False
    for p in planners:
        parts = []
        for pe in PE_LEVELS:
            v = [x for x in (_m(cells, (p, pf, pe), E) for pf in PF_LEVELS) if x is not None]
            if len(v) < 2:
                continue
            testable = True
            mono = all(x > y for x, y in zip(v, v[1:]))
            ok &= mono
            parts.append(f"P_error {pe:g}: {_seq(v)}" + ("" if mono else " (not monotone)"))
        if parts:
            rows.append(f"{PLANNER_LABEL[p]}: " + "; ".join(parts))
    out.append((ok if testable else None,
                "Human errors fall with P_follow (mean errors at P_follow 0.3 → 0.6 → 0.9). Ours: "
                + (" | ".join(rows) if rows else "cells missing") + ". Paper, adaptive: " + "; ".join(
                    f"P_error {pe:g}: {_seq([study.PAPER_ERRORS[(pf, pe)][2] for pf in PF_LEVELS])}"
                    for pe in PE_LEVELS) + "."))

    def row(cmp, planner, pf, pe):
        if not len(cmp):
            return None
        r = cmp[(cmp.planner == planner) & (cmp.p_follow == pf) & (cmp.p_error == pe)]
        return None if not len(r) else r.iloc[0]

    # 3. leading, accurate human: the non-adaptive planners assign more
    parts, ok, testable = [], True, False
    for p in NONADAPTIVE:
        r = row(cmp_asg, p, 0.3, 0.1)
        if r is None:
            continue
        testable = True
        good = r["diff"] > 0 and r.p_anova < ALPHA
        ok &= bool(good)
        parts.append(
            f"{PLANNER_LABEL[p]} {r.mean_a:.2f} vs adaptive {r.mean_b:.2f} (diff {r['diff']:+.2f}, ANOVA p "
            f"{_fmt_p(r.p_anova)}, g {_fmt(r.g)}; paper {paper_value(A, p, 0.3, 0.1):g} vs "
            f"{paper_value(A, ADAPTIVE, 0.3, 0.1):g}, significant)"
        )
    out.append((ok if testable else None,
                "With a leading, accurate human (P_follow 0.3, P_error 0.1) the non-adaptive planners assign more "
                "subtasks to the human than the adaptive one (difference > 0 and ANOVA p < 0.05). Ours: "
                + ("; ".join(parts) if parts else "cells missing") + "."))

    # 4. leading human: the adaptive planner assigns more as P_error grows
    va = [_m(cells, (ADAPTIVE, 0.3, pe), A) for pe in PE_LEVELS]
    if None in va:
        out.append((None, "With a leading human, the adaptive planner assigns more as P_error grows: cells missing."))
    else:
        rising = all(x < y for x, y in zip(va, va[1:]))
        parts, gap_ok = [], True
        for p in NONADAPTIVE:
            vn = [_m(cells, (p, 0.3, pe), A) for pe in PE_LEVELS]
            if None in vn:
                continue
            gaps = [a - n for a, n in zip(va, vn)]
            g_ok = all(x < y for x, y in zip(gaps, gaps[1:]))
            gap_ok &= g_ok
            pg = [paper_value(A, ADAPTIVE, 0.3, pe) - paper_value(A, p, 0.3, pe) for pe in PE_LEVELS]
            parts.append(f"adaptive − {PLANNER_LABEL[p]}: {' → '.join(f'{g:+.2f}' for g in gaps)} "
                         f"({'rising' if g_ok else 'not rising'}; paper {' → '.join(f'{g:+.2f}' for g in pg)})")
        pa = [paper_value(A, ADAPTIVE, 0.3, pe) for pe in PE_LEVELS]
        out.append((None if not parts else rising and gap_ok,
                    "With a leading human (P_follow 0.3) the adaptive planner assigns more as P_error grows: its "
                    "mean assignments rise with P_error, and so does its difference to each non-adaptive planner. "
                    f"Ours: adaptive {_seq(va)} ({'rising' if rising else 'not rising'}; paper {_seq(pa)}); "
                    + "; ".join(parts) + "."))

    # 5. following human: the planners are alike
    parts, ok, testable = [], True, False
    for metric, cmp in ((A, cmp_asg), (E, cmp_err)):
        for p in NONADAPTIVE:
            for pe in PE_LEVELS:
                r = row(cmp, p, 0.9, pe)
                if r is None:
                    continue
                testable = True
                differs = r.p_anova < ALPHA and abs(r.g) >= SMALL_EFFECT
                ok &= not differs
                if differs:
                    parts.append(f"{'assigned' if metric == A else 'errors'}, {PLANNER_LABEL[p]}, P_error {pe:g}: "
                                 f"diff {r['diff']:+.2f}, p {_fmt_p(r.p_anova)}, g {_fmt(r.g)}")
    if testable:
        sub = cmp_asg[cmp_asg.p_follow == 0.9] if len(cmp_asg) else cmp_asg
        gmax = float(np.nanmax(np.abs(sub.g))) if len(sub) else float("nan")
        text = ("With a following human (P_follow 0.9) the planners are alike: no comparison of assignments or "
                f"errors differs both significantly (ANOVA p < {ALPHA}) and by more than a small effect "
                f"(|g| ≥ {SMALL_EFFECT}). Ours: " + ("; ".join(parts) if parts else
                f"none does; largest |g| of the assignments {gmax:.2f}") + ". Paper: no significant cell.")
    else:
        text = "With a following human the planners are alike: cells missing."
    out.append((ok if testable else None, text))
    return out


# --- cells -----------------------------------------------------------------------------------


def cells_table(col: Collection) -> pd.DataFrame:
    rows = []
    for c in col.cells:
        ep = c.episodes
        cfg = c.manifest.get("config") or {}
        d = (cfg.get("human") or {}).get("drift") or {}
        flat = group_config(cfg)
        r = {"cell": c.name, "group": c.group, "world": flat.get("scenario.name"),
             "robot_time_ratio": flat.get(RATIO_KEY),
             "human": c.human, "planner": c.planner, "p_follow": c.p_follow, "p_error": c.p_error,
             "drift_at": d.get("at_fraction"), "drift_p_follow": d.get("p_follow"), "drift_p_error": d.get("p_error"),
             "seed": c.manifest.get("seed"), "n": len(ep), "wall_s": c.manifest.get("wall_s"),
             "version": c.manifest.get("version")}
        for s in ("done", "timeout", "stuck"):
            r[f"n_{s}"] = int((ep.status == s).sum())
        for metric in ("n_human_errors", "n_assigned_to_human", "n_assigned_to_robot", "makespan"):
            m, lo, hi, n = stats.mean_ci(ep[metric])
            r[metric], r[f"{metric}_lo"], r[f"{metric}_hi"] = m, lo, hi
        rows.append(r)
    return pd.DataFrame(rows)


def cells_markdown(col: Collection, ct: pd.DataFrame) -> str:
    lines = [f"# Cells of {col.root}", ""]
    if col.sweep:
        s = col.sweep
        lines += [f"Sweep `{s.get('sweep')}` ({s.get('description', '')}); status {s.get('status')}, "
                  f"wall time {s.get('wall_s', '?')} s.", ""]
    multi = len(col.groups) > 1
    if multi:
        lines += [f"{len(col.groups)} groups of cells that differ in more than the seed, reported apart "
                  "(groups/<group>/): " + "; ".join(f"`{g.label}` ({len(g.cells)} cells)" for g in col.groups), ""]
    lines += ["| cell | " + ("group | " if multi else "") + "planner | human | N | done / timeout / stuck | errors | "
              "assigned to human | assigned to robot | makespan, s |",
              "|---|---|---|---|---|---|---|---|---|" + ("---|" if multi else "")]
    for c in col.cells:
        ep = c.episodes
        st = " / ".join(str(int((ep.status == s).sum())) for s in ("done", "timeout", "stuck"))
        lines.append(
            f"| {c.name} | " + (f"{c.group} | " if multi else "") +
            f"{c.planner} | {c.human} | {len(ep)} | {st} | {_mean_cell(ep.n_human_errors)} | "
            f"{_mean_cell(ep.n_assigned_to_human)} | {_mean_cell(ep.n_assigned_to_robot)} | "
            f"{_mean_cell(ep.makespan, 0)} |"
        )
    # planners compared for each human
    by_human: dict = {}
    for c in col.cells:  # a human is compared with itself only inside its group
        by_human.setdefault((c.group_key, c.human), {})[c.planner] = c
    rows = []
    for (gk, h), ps in by_human.items():
        if multi:
            h = f"{h} ({next(iter(ps.values())).group})"
        if ADAPTIVE not in ps:
            continue
        for p in NONADAPTIVE:
            if p not in ps:
                continue
            for metric in ("n_human_errors", "n_assigned_to_human", "makespan"):
                a, b = ps[p].episodes, ps[ADAPTIVE].episodes
                r = compare(a[metric], b[metric], _paired(a, b, metric))
                rows.append(f"| {h} | {PLANNER_LABEL[p]} | {metric} | {r['diff']:+.2f} | {_fmt_p(r.get('p_anova'))} | "
                            f"{_fmt_p(r.get('p_welch'))} | {_fmt(r['g'])} | {_fmt_p(r['p_paired'])} |")
    if rows:
        lines += ["", "## Planners compared, per human", "",
                  "diff = non-adaptive − adaptive; ANOVA and Welch p; Hedges' g; paired p over common random numbers.",
                  "", "| human | planner | metric | diff | ANOVA p | Welch p | g | paired p |",
                  "|---|---|---|---|---|---|---|---|"] + rows
    if col.skipped or col.duplicates:
        lines += ["", "## Left out", ""]
        lines += [f"- {f}: {why}" for f, why in col.skipped]
        lines += [f"- {f}: same config as {kept}" for f, kept in col.duplicates]
    return "\n".join(lines) + "\n"


# --- figures ---------------------------------------------------------------------------------


def step_on_grid(traj: pd.DataFrame, t_end: np.ndarray, columns, grid=GRID) -> dict:
    """Per episode, each column held from one decision to the next, on normalised time ``grid``.

    ``traj`` has ``row`` (the episode's row in episodes.parquet), ``t`` and the columns; time is
    divided by the episode's ``t_end``. Before an episode's first decision its first value holds.
    Returns {column: array (episodes, len(grid))}.
    """
    tr = traj[np.isfinite(traj.t)]
    rows = tr.row.to_numpy(np.int64)
    te = np.asarray(t_end, float)[rows]
    tn = np.clip(np.where(te > 0, tr.t.to_numpy(float) / np.where(te > 0, te, 1), 0.0), 0.0, 1.0)
    key = rows * 2.0 + tn
    order = np.lexsort((tr.decision.to_numpy() if "decision" in tr else tn, key))
    key = key[order]
    uniq = np.unique(rows)
    q = uniq[:, None] * 2.0 + np.asarray(grid)[None, :]
    pos = np.searchsorted(key, q, side="right") - 1
    first = np.searchsorted(key, uniq * 2.0, side="left")
    pos = np.maximum(pos, first[:, None])
    return {c: tr[c].to_numpy(float)[order][pos] for c in columns}


def _band(ax, x, y: np.ndarray, color, label, ls="-", clip=None):
    """Mean of the rows of y with its 95% CI as a band (clipped to ``clip``, the range of the mean)."""
    n = y.shape[0]
    m = y.mean(axis=0)
    if n > 1:
        half = sps.t.ppf(0.5 + stats.CONFIDENCE / 2, n - 1) * y.std(axis=0, ddof=1) / math.sqrt(n)
        lo, hi = m - half, m + half
        if clip is not None:
            lo, hi = np.clip(lo, *clip), np.clip(hi, *clip)
        ax.fill_between(x, lo, hi, color=color, alpha=0.2, lw=0)
    ax.plot(x, m, color=color, label=label, lw=1.8, ls=ls)


def _grid_for(c: Cell, columns):
    if c.trajectories is None or not len(c.trajectories):
        return None
    return step_on_grid(c.trajectories, c.episodes.t_end.to_numpy(float), columns)


PF_COLORS = {0.3: "#d62728", 0.6: "#ff7f0e", 0.9: "#1f77b4"}
PE_COLORS = {0.1: "#2ca02c", 0.4: "#9467bd", 0.8: "#8c564b"}
PLANNER_COLORS = {"nonadaptive_e0": "#7f7f7f", "nonadaptive_e035": "#17becf", "adaptive": "#d62728"}
BLOCK_COLORS = {"green": "#2ca02c", "orange": "#ff7f0e", "pink": "#e377c2", "blue": "#1f77b4"}


def _const(col: Collection):
    return [c for c in col.cells if not c.drift]


def fig_beliefs(col: Collection, path: Path, n_note: str) -> Path | None:
    import matplotlib.pyplot as plt

    cells = [c for c in _const(col) if c.planner == ADAPTIVE and c.trajectories is not None]
    if not cells:
        return None
    pes = _levels([(None, c.p_follow, c.p_error) for c in cells], 2, PE_LEVELS)
    fig, axes = plt.subplots(2, len(pes), figsize=(4.2 * len(pes), 6.4), sharex=True, sharey="row", squeeze=False)
    for j, pe in enumerate(pes):
        for c in sorted((c for c in cells if c.p_error == pe), key=lambda c: c.p_follow):
            g = _grid_for(c, ("p_f", "p_e"))
            color = PF_COLORS.get(c.p_follow)
            _band(axes[0, j], GRID, g["p_f"], color, f"P_follow {c.p_follow:g}", clip=(0, 1))
            _band(axes[1, j], GRID, g["p_e"], color, f"P_follow {c.p_follow:g}", clip=(0, 1))
        axes[1, j].axhline(pe, color="k", ls=":", lw=1)
        axes[0, j].set_title(f"P_error = {pe:g}")
        axes[1, j].set_xlabel("normalised time t / t_end")
    for j in range(len(pes)):
        for pf in sorted({c.p_follow for c in cells}):
            axes[0, j].axhline(pf, color=PF_COLORS.get(pf), ls=":", lw=1)
    axes[0, 0].set_ylabel("p_f = E[α_f]  (dotted: P_follow)")
    axes[1, 0].set_ylabel("p_e = E[α_e]  (dotted: P_error)")
    for ax in axes.flat:
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="lower left", fontsize=8)
    fig.suptitle(f"Adaptive planner: mean beliefs over the task by P_follow (bands: 95% CI of the mean; {n_note})",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fig_cumulative(col: Collection, path: Path, n_note: str) -> Path | None:
    import matplotlib.pyplot as plt

    cells = [c for c in _const(col) if c.trajectories is not None]
    if not cells:
        return None
    planners = [p for p in PLANNERS if any(c.planner == p for c in cells)]
    pfs = _levels([(None, c.p_follow, c.p_error) for c in cells], 1, PF_LEVELS)
    fig, axes = plt.subplots(len(planners), len(pfs), figsize=(4.2 * len(pfs), 3.1 * len(planners)),
                             sharex=True, sharey=True, squeeze=False)
    for i, p in enumerate(planners):
        for j, pf in enumerate(pfs):
            ax = axes[i, j]
            for c in sorted((c for c in cells if c.planner == p and c.p_follow == pf), key=lambda c: c.p_error):
                g = _grid_for(c, ("cum_assigned_to_human",))
                _band(ax, GRID, g["cum_assigned_to_human"], PE_COLORS.get(c.p_error), f"P_error {c.p_error:g}")
            ax.set_title(f"{PLANNER_LABEL[p]}, P_follow = {pf:g}", fontsize=9)
            ax.grid(alpha=0.3)
            if i == len(planners) - 1:
                ax.set_xlabel("normalised time t / t_end")
            if j == 0:
                ax.set_ylabel("subtasks assigned to the human")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    fig.suptitle(f"Cumulative subtasks assigned to the human (R2) by P_error (bands: 95% CI; {n_note})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fig_colors(col: Collection, path: Path, n_note: str) -> Path | None:
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from hrcsim.model import task

    cells = _const(col)
    if not cells or not all(f"n_robot_{c}" in cells[0].episodes for c in task.COLORS):
        return None
    planners = [p for p in PLANNERS if any(c.planner == p for c in cells)]
    keys = [(None, c.p_follow, c.p_error) for c in cells]
    pfs, pes = _levels(keys, 1, PF_LEVELS), _levels(keys, 2, PE_LEVELS)
    by = {(c.planner, c.p_follow, c.p_error): c.episodes for c in cells}
    fig, axes = plt.subplots(len(pfs), len(pes), figsize=(4.4 * len(pes), 3.0 * len(pfs)), sharey=True,
                             squeeze=False)
    w = 0.8 / max(1, len(planners))
    short = {"nonadaptive_e0": "N0", "nonadaptive_e035": "N.35", "adaptive": "A"}
    for i, pf in enumerate(pfs):
        for j, pe in enumerate(pes):
            ax = axes[i, j]
            for k, p in enumerate(planners):
                ep = by.get((p, pf, pe))
                if ep is None:
                    continue
                x = np.arange(len(task.COLORS)) - 0.4 + w * (k + 0.5)
                robot = [ep[f"n_robot_{c}"].mean() for c in task.COLORS]
                human = [ep[f"n_human_{c}"].mean() for c in task.COLORS]
                cols = [BLOCK_COLORS[c] for c in task.COLORS]
                ax.bar(x, robot, w * 0.92, color=cols, edgecolor="k", lw=0.5)
                ax.bar(x, human, w * 0.92, bottom=robot, color=cols, alpha=0.35, edgecolor="k", lw=0.5, hatch="//")
                for xx in x:
                    ax.text(xx, -0.35, short.get(p, p), ha="center", va="top", fontsize=6)
            ax.set_xticks(np.arange(len(task.COLORS)))
            ax.set_xticklabels(task.COLORS)
            ax.tick_params(axis="x", pad=10)
            ax.set_ylim(-0.1, 5.4)
            ax.set_title(f"P_follow {pf:g}, P_error {pe:g}", fontsize=9)
            ax.grid(axis="y", alpha=0.3)
            if j == 0:
                ax.set_ylabel("correct placements (mean)")
    handles = [Patch(facecolor="0.5", edgecolor="k", label="robot"),
               Patch(facecolor="0.5", alpha=0.35, hatch="//", edgecolor="k", label="human")]
    fig.legend(handles=handles, loc="upper right", fontsize=8)
    fig.suptitle("Per-color split of the subtasks between robot (solid) and human (hatched); bars: "
                 + ", ".join(f"{short[p]} = {PLANNER_LABEL[p]}" for p in planners) + f" ({n_note})", fontsize=9)
    fig.tight_layout(rect=(0, 0, 0.93, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fig_means(cells: dict, path: Path, n_note: str) -> Path | None:
    import matplotlib.pyplot as plt

    if not cells:
        return None
    keys = list(cells)
    pfs, pes = _levels(keys, 1, PF_LEVELS), _levels(keys, 2, PE_LEVELS)
    planners = [p for p in PLANNERS if any(k[0] == p for k in keys)]
    metrics = (("n_human_errors", "mean human errors (Table III)"),
               ("n_assigned_to_human", "mean assigned to the human (Table IV)"))
    fig, axes = plt.subplots(2, len(pfs), figsize=(4.2 * len(pfs), 6.4), sharex=True, sharey="row", squeeze=False)
    for i, (metric, ylabel) in enumerate(metrics):
        for j, pf in enumerate(pfs):
            ax = axes[i, j]
            for k, p in enumerate(planners):
                dx = (k - (len(planners) - 1) / 2) * 0.018
                xs, m, lo, hi, pv = [], [], [], [], []
                for pe in pes:
                    ep = cells.get((p, pf, pe))
                    if ep is None:
                        continue
                    mm, l, h, n = stats.mean_ci(ep[metric])
                    xs.append(pe + dx)
                    m.append(mm)
                    lo.append(mm - l if n > 1 else 0)
                    hi.append(h - mm if n > 1 else 0)
                    pv.append(paper_value(metric, p, pf, pe))
                if not xs:
                    continue
                color = PLANNER_COLORS.get(p)
                ax.errorbar(xs, m, yerr=[lo, hi], color=color, marker="o", ms=4, capsize=3, label=PLANNER_LABEL[p])
                pp = [(x, v) for x, v in zip(xs, pv) if v is not None]
                if pp:
                    ax.plot([x for x, _ in pp], [v for _, v in pp], color=color, marker="x", ls=":", lw=1, ms=6)
            ax.set_title(f"P_follow = {pf:g}", fontsize=9)
            ax.set_xticks(pes)
            ax.grid(alpha=0.3)
            if i == 1:
                ax.set_xlabel("P_error")
            if j == 0:
                ax.set_ylabel(ylabel)
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Ours: mean with 95% CI (o, solid); the paper's (x, dotted; 15 runs per cell); {n_note}",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fig_drift(col: Collection, path: Path, n_note: str) -> Path | None:
    import matplotlib.pyplot as plt

    drift = [c for c in col.cells if c.drift and c.planner == ADAPTIVE and c.trajectories is not None]
    if not drift:
        return None
    fig, axes = plt.subplots(len(drift), 3, figsize=(13, 3.0 * len(drift)), sharex=True, squeeze=False)
    const = {(c.p_follow, c.p_error): c for c in col.cells
             if not c.drift and c.planner == ADAPTIVE and c.trajectories is not None}
    for i, c in enumerate(drift):
        d = (c.manifest.get("config") or {}).get("human", {}).get("drift", {})
        after = (d.get("p_follow") if d.get("p_follow") is not None else c.p_follow,
                 d.get("p_error") if d.get("p_error") is not None else c.p_error)
        refs = [("before", const.get((c.p_follow, c.p_error))), ("after", const.get((_k(after[0]), _k(after[1]))))]
        for k, (col_name, lab) in enumerate((("p_f", "p_f = E[α_f]"), ("p_e", "p_e = E[α_e]"),
                                             ("cum_assigned_to_human", "assigned to the human"))):
            ax = axes[i, k]
            clip = (0, 1) if k < 2 else None
            _band(ax, GRID, _grid_for(c, (col_name,))[col_name], "#d62728", c.human, clip=clip)
            for (which, r), color in zip(refs, ("#7f7f7f", "#1f77b4")):
                if r is not None and r is not c:
                    _band(ax, GRID, _grid_for(r, (col_name,))[col_name], color,
                          f"constant {r.human} ({which})", ls="--", clip=clip)
            ax.set_ylabel(lab)
            ax.grid(alpha=0.3)
            if k < 2:
                ax.set_ylim(-0.02, 1.02)
            if i == len(drift) - 1:
                ax.set_xlabel("normalised time t / t_end")
        axes[i, 0].set_title(c.human, fontsize=9, loc="left")
        axes[i, 2].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Adaptive planner and drifting humans (drift at a fraction of correct placements; {n_note})",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# --- the command -----------------------------------------------------------------------------


def _n_note(col: Collection) -> str:
    ns = sorted({len(c.episodes) for c in col.cells})
    return f"N = {ns[0]} per cell" if len(ns) == 1 else f"N = {ns[0]}..{ns[-1]} per cell"


GROUP_DIR = "groups"
# What a one-group report writes at the top that a report of several groups writes per group only.
_PER_GROUP_ONLY = ("table3.tex", "table4.tex", "table3_tests.csv", "table4_tests.csv",
                   "figures/beliefs_by_pfollow.png", "figures/cumulative_assigned_by_perror.png",
                   "figures/color_split.png", "figures/table_means.png", "figures/drift_beliefs.png")


def _head(col: Collection, g: Group | None = None) -> str:
    n_note = _n_note(col)
    wall = (col.sweep or {}).get("wall_s")
    return (f"{n_note} (paper: 15). {len(col.cells)} cells from `{col.root}`"
            + (f", group `{g.label}`" if g is not None and g.label else "")
            + (f"; sweep wall time {wall} s" if wall is not None else "") + ".")


def report_group(col: Collection, g: Group, out: Path, figures: bool = True) -> dict:
    """Tables, the paper match, findings and figures of one group's cells, written into ``out``."""
    sub = _sub(col, g)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    tcells, pooled = table_cells(sub)
    n_note = _n_note(sub)
    head = _head(sub, g)
    opts = world_options(g.cells)
    world = world_block(opts)
    if g.label:
        world = [f"**Group `{g.label}`**: one of several groups in this folder; its cells are never pooled with "
                 "another group's.", ""] + world
    cmps = {}
    for name, (metric, title) in TABLES.items():
        md, cmp = table_markdown(tcells, pooled, metric, title, head, world)
        cmps[metric] = cmp
        (out / f"{name}.md").write_text(md)
        (out / f"{name}.tex").write_text(table_latex(tcells, cmp, metric, title, name))
        written[f"{name}.md"] = out / f"{name}.md"
        written[f"{name}.tex"] = out / f"{name}.tex"
        if len(cmp):
            cmp.to_csv(out / f"{name}_tests.csv", index=False)
    match = paper_match(tcells)
    match.to_csv(out / "paper_match.csv", index=False)
    (out / "paper_match.md").write_text(paper_match_markdown(match, head, world))
    written["paper_match.md"], written["paper_match.csv"] = out / "paper_match.md", out / "paper_match.csv"
    fl = findings(tcells, cmps["n_human_errors"], cmps["n_assigned_to_human"])
    lines = ["# The paper's qualitative findings", "", *world, head, world_sentence(opts), ""]
    for i, (ok, text) in enumerate(fl, 1):
        lines.append(f"{i}. {_verdict(ok)}: {text}")
    n_ok = sum(1 for ok, _ in fl if ok)
    lines += ["", f"{n_ok} of {len(fl)} findings reproduced. {match_summary(match)} (paper_match.md)"]
    if col.skipped:
        lines += ["", f"Left out: {len(col.skipped)} folder(s) without a verified manifest (see cells.md)."]
    (out / "findings.md").write_text("\n".join(lines) + "\n")
    written["findings.md"] = out / "findings.md"
    if figures:
        fd = out / "figures"
        fd.mkdir(exist_ok=True)
        for fname, fn in (
            ("beliefs_by_pfollow.png", lambda p: fig_beliefs(sub, p, n_note)),
            ("cumulative_assigned_by_perror.png", lambda p: fig_cumulative(sub, p, n_note)),
            ("color_split.png", lambda p: fig_colors(sub, p, n_note)),
            ("table_means.png", lambda p: fig_means(tcells, p, n_note)),
            ("drift_beliefs.png", lambda p: fig_drift(sub, p, n_note)),
        ):
            p = fn(fd / fname)
            if p is not None:
                written[f"figures/{fname}"] = p
    return {"written": written, "findings": fl, "match": match, "cells": tcells, "options": opts}


def _groups_index(col: Collection, results: dict, out: Path) -> dict:
    """The top-level files of a folder of several groups: where each group's report is, and a summary."""
    written = {}
    varying = sorted({part.split("=")[0] for g in col.groups for part in g.label.split(", ") if g.label})
    intro = [f"This folder holds {len(col.groups)} groups of cells whose configs differ in more than the seed "
             f"({', '.join(f'`{k}`' for k in varying)}). Each group is reported on its own under "
             f"`{GROUP_DIR}/<group>/`; no table cell pools cells of two groups.", ""]
    for name, (metric, title) in TABLES.items():
        lines = [f"# {title}, per group", "", *intro, "| group | world | paper means inside our 15-run interval "
                 "| table |", "|---|---|---|---|"]
        for g in col.groups:
            r = results[g.key]
            short = METRIC_SHORT[metric]
            c = match_counts(r["match"])[short]
            lines.append(f"| {g.label} | {g.world} | {c[0]} of {c[1]} | {GROUP_DIR}/{g.slug}/{name}.md |")
        (out / f"{name}.md").write_text("\n".join(lines) + "\n")
        written[f"{name}.md"] = out / f"{name}.md"
    lines = ["# The paper's qualitative findings, per group", "", *intro,
             "| group | world | " + " | ".join(FINDING_SHORT) + " | paper means inside | findings |",
             "|---|---|" + "---|" * len(FINDING_SHORT) + "---|---|"]
    for g in col.groups:
        r = results[g.key]
        c = match_counts(r["match"])["total"]
        lines.append(f"| {g.label} | {g.world} | " + " | ".join(_verdict(ok) for ok, _ in r["findings"])
                     + f" | {c[0]} of {c[1]} | {GROUP_DIR}/{g.slug}/findings.md |")
    for g in col.groups:
        r = results[g.key]
        lines += ["", f"## Group `{g.label}`", "", *world_block(r["options"]), world_sentence(r["options"]), ""]
        lines += [f"{i}. {_verdict(ok)}: {FINDING_SHORT[i - 1].split('. ', 1)[1]}"
                  for i, (ok, _) in enumerate(r["findings"], 1)]
    if col.skipped:
        lines += ["", f"Left out: {len(col.skipped)} folder(s) without a verified manifest (see cells.md)."]
    (out / "findings.md").write_text("\n".join(lines) + "\n")
    written["findings.md"] = out / "findings.md"
    frames = []
    for g in col.groups:
        m = results[g.key]["match"].copy()
        m.insert(0, "group", g.label)
        frames.append(m)
    allm = pd.concat(frames, ignore_index=True)
    allm.to_csv(out / "paper_match.csv", index=False)
    lines = ["# Our cells against the paper's means, per group", "", *intro, MATCH_NOTE, "",
             "| group | world | inside / compared: errors | assigned | total | details |", "|---|---|---|---|---|---|"]
    for g in col.groups:
        c = match_counts(results[g.key]["match"])
        lines.append(f"| {g.label} | {g.world} | {c['errors'][0]} of {c['errors'][1]} | {c['assigned'][0]} of "
                     f"{c['assigned'][1]} | {c['total'][0]} of {c['total'][1]} | {GROUP_DIR}/{g.slug}/paper_match.md |")
    (out / "paper_match.md").write_text("\n".join(lines) + "\n")
    written["paper_match.md"], written["paper_match.csv"] = out / "paper_match.md", out / "paper_match.csv"
    for rel in _PER_GROUP_ONLY:  # a one-group report's files of an earlier run would now mislead
        (out / rel).unlink(missing_ok=True)
    return written


def _only_report_files(d: Path) -> bool:
    """Whether a folder holds nothing but what a report writes (so it may be removed)."""
    return all(f.is_dir() or f.suffix in (".md", ".csv", ".tex", ".png") for f in d.rglob("*"))


# --- the time-ratio view ---------------------------------------------------------------------


def ratio_series(groups: list[Group]) -> list[tuple[str, list[Group]]]:
    """Groups that differ only in scenario.robot_time_ratio, as series (label of what else they share,
    groups in the order of the ratio); none when the ratio does not vary."""
    if len({_canon(g.ratio) for g in groups}) < 2:
        return []
    by: dict = {}
    for g in groups:
        rest = tuple((k, v) for k, v in g.key if k != RATIO_KEY)
        by.setdefault(rest, []).append(g)
    out = []
    for gs in by.values():
        if len({_canon(g.ratio) for g in gs}) < 2:
            continue
        gs = sorted(gs, key=lambda g: _sort_value(g.ratio))
        label = ", ".join(f"{name}={v}" for k, name, v in gs[0].parts if k != RATIO_KEY)
        out.append((label, gs))
    return out


def _ratio_text(r) -> str:
    return "own" if r is None else _val(r)


RATIO_PANEL = [(p, pf, 0.8) for p in PLANNERS for pf in (0.3, 0.9)]


def ratio_markdown(label: str, gs: list[Group], results: dict) -> str:
    opts = world_options([c for g in gs for c in g.cells])
    opts.pop(RATIO_KEY, None)
    world = world_block(opts)
    world = [ln for ln in world if "robot_time_ratio" not in ln]
    cols = [_ratio_text(g.ratio) for g in gs]
    lines = ["# The paper's findings against the robot/human time ratio", "",
             (f"Groups sharing `{label}`, one per value of " if label else "One group per value of ")
             + "`scenario.robot_time_ratio` (robot times scaled so that total robot time / total human time "
             "equals it; `own`: the world's own times). Each column is a group's report under "
             f"`{GROUP_DIR}/<group>/`.", "", *world,
             "| finding | " + " | ".join(f"ratio {c}" for c in cols) + " |", "|---|" + "---|" * len(cols)]
    for i, name in enumerate(FINDING_SHORT):
        lines.append(f"| {name} | " + " | ".join(_verdict(results[g.key]["findings"][i][0]).strip("*")
                                               for g in gs) + " |")
    for short in ("errors", "assigned", "total"):
        lines.append(f"| paper means inside our 15-run interval ({short}) | " + " | ".join(
            "{} of {}".format(*match_counts(results[g.key]["match"])[short]) for g in gs) + " |")
    lines += ["", "## Means at P_error 0.8", "",
              "Ours per ratio; the paper's mean (its own world and timing) in the last column.", "",
              "| metric | planner | P_follow | " + " | ".join(f"ratio {c}" for c in cols) + " | paper |",
              "|---|---|---|" + "---|" * len(cols) + "---|"]
    for metric, short in METRIC_SHORT.items():
        for p, pf, pe in RATIO_PANEL:
            vals = [_m(results[g.key]["cells"], (p, pf, pe), metric) for g in gs]
            if all(v is None for v in vals):
                continue
            pv = paper_value(metric, p, pf, pe)
            lines.append(f"| {short} | {PLANNER_LABEL[p]} | {pf:g} | " + " | ".join(_fmt(v) for v in vals)
                         + f" | {'—' if pv is None else f'{pv:g}'} |")
    return "\n".join(lines) + "\n"


VERDICT_COLORS = {True: "#4daf4a", False: "#e41a1c", None: "#bdbdbd"}
VERDICT_SHORT = {True: "reproduced", False: "not reproduced", None: "not testable"}


def fig_findings_by_ratio(label: str, gs: list[Group], results: dict, path: Path) -> Path:
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch, Rectangle

    cols = [_ratio_text(g.ratio) for g in gs]
    nf = len(FINDING_SHORT)
    fig = plt.figure(figsize=(13.5, 5.6))
    gsp = fig.add_gridspec(2, 2, width_ratios=(1.45, 1.0), hspace=0.42, wspace=0.28,
                           left=0.25, right=0.985, top=0.86, bottom=0.2)
    ax = fig.add_subplot(gsp[:, 0])
    for j, g in enumerate(gs):
        for i, (ok, _) in enumerate(results[g.key]["findings"]):
            ax.add_patch(Rectangle((j, i), 1, 1, facecolor=VERDICT_COLORS[ok], edgecolor="white", lw=2))
            ax.text(j + 0.5, i + 0.5, {True: "yes", False: "no", None: "n/t"}[ok], ha="center", va="center",
                    fontsize=8, color="white" if ok is not None else "black")
    ax.set_xlim(0, len(gs))
    ax.set_ylim(nf, 0)
    ax.set_xticks(np.arange(len(gs)) + 0.5)
    ax.set_xticklabels(cols, fontsize=9)
    ax.set_yticks(np.arange(nf) + 0.5)
    ax.set_yticklabels(FINDING_SHORT, fontsize=8)
    ax.set_xlabel("robot_time_ratio (total robot time / total human time)", fontsize=9)
    ax.tick_params(length=0)
    for sp in ax.spines.values():
        sp.set_visible(False)
    inside = ["{}/{}".format(*match_counts(results[g.key]["match"])["total"]) for g in gs]
    for j, t in enumerate(inside):
        ax.text(j + 0.5, -0.12, t, ha="center", va="bottom", fontsize=7)
    ax.text(-0.02, -0.12, "paper means in 15-run interval:", ha="right", va="bottom", fontsize=7,
            transform=ax.get_yaxis_transform())
    ax.legend(handles=[Patch(facecolor=VERDICT_COLORS[k], label=v) for k, v in VERDICT_SHORT.items()],
              loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8, frameon=False)
    x = np.arange(len(gs))
    styles = {0.3: "-", 0.9: "--"}
    short = {"nonadaptive_e0": "N0", "nonadaptive_e035": "N.35", "adaptive": "A"}
    for r, (metric, ylabel) in enumerate((("n_human_errors", "mean errors"), ("n_assigned_to_human",
                                                                              "mean assigned to human"))):
        a2 = fig.add_subplot(gsp[r, 1])
        for p, pf, pe in RATIO_PANEL:
            vals = [_m(results[g.key]["cells"], (p, pf, pe), metric) for g in gs]
            y = np.array([np.nan if v is None else v for v in vals])
            if np.isfinite(y).any():
                a2.plot(x, y, color=PLANNER_COLORS.get(p), ls=styles[pf], marker="o", ms=3.5, lw=1.4,
                        label=f"{short[p]}, P_follow {pf:g}")
            pv = paper_value(metric, p, pf, pe)
            if pv is not None:
                a2.plot([len(gs) + 0.4], [pv], color=PLANNER_COLORS.get(p), marker="x" if pf == 0.3 else "+",
                        ms=6, ls="none")
        a2.set_xticks([*x, len(gs) + 0.4])
        a2.set_xticklabels([*cols, "paper"], fontsize=8)
        a2.set_ylabel(ylabel, fontsize=8)
        a2.tick_params(labelsize=8)
        a2.grid(alpha=0.3)
        a2.set_title(f"{ylabel}, P_error 0.8", fontsize=9)
        if r == 1:
            a2.set_xlabel("robot_time_ratio", fontsize=8)
            a2.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.3), frameon=False,
                      handlelength=2.6, columnspacing=1.0)
    n_note = _n_note(Collection(Path("."), [c for g in gs for c in g.cells]))
    fig.suptitle("The paper's five findings against the robot/human time ratio"
                 + (f" ({label})" if label else "") + f"; {n_note}\nright: A = adaptive, N0 / N.35 = non-adaptive "
                 "α_e = 0 / 0.35; x / + at 'paper': the paper's means (P_follow 0.3 / 0.9)", fontsize=9.5)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def ratio_view(col: Collection, results: dict, out: Path, figures: bool = True) -> dict:
    """findings_by_time_ratio.md (and figures/findings_by_time_ratio.png): each finding at each ratio."""
    written = {}
    series = ratio_series(col.groups)
    for label, gs in series:
        stem = "findings_by_time_ratio" + ("" if len(series) == 1 else "_" + sweep._sanitize(label)[:60])
        (out / f"{stem}.md").write_text(ratio_markdown(label, gs, results))
        written[f"{stem}.md"] = out / f"{stem}.md"
        if figures:
            (out / "figures").mkdir(exist_ok=True)
            written[f"figures/{stem}.png"] = fig_findings_by_ratio(label, gs, results, out / "figures" / f"{stem}.png")
    return written


def build(root, out=None, figures: bool = True) -> dict:
    """Write the report of the sweep folder ``root``; returns {what: path}.

    One group (every cell's config equal but for the human, the planner and the seed): the tables,
    paper match, findings and figures go into ``out``. Several groups: each group's go into
    ``out/groups/<group>/``, and ``out`` gets an index of them (and, when the groups differ in
    ``scenario.robot_time_ratio``, the findings against the ratio)."""
    import matplotlib

    matplotlib.use("Agg")
    col = collect(root)
    if not col.cells:
        why = "; ".join(f"{f}: {r}" for f, r in col.skipped[:5])
        raise ReportError(f"{root}: no finished cell (no verified manifest.json)" + (f" — {why}" if why else ""))
    out = Path(out) if out else Path(root)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    results = {}
    if len(col.groups) == 1:
        g = col.groups[0]
        results[g.key] = report_group(col, g, out, figures)
        written.update(results[g.key]["written"])
    else:
        gd = out / GROUP_DIR
        if gd.is_dir():  # groups of an earlier report that this folder no longer has
            keep = {g.slug for g in col.groups}
            for d in gd.iterdir():
                if d.is_dir() and d.name not in keep and _only_report_files(d):
                    shutil.rmtree(d)
        for g in col.groups:
            results[g.key] = report_group(col, g, gd / g.slug, figures)
            written.update({f"{GROUP_DIR}/{g.slug}/{k}": v for k, v in results[g.key]["written"].items()})
        written.update(_groups_index(col, results, out))
        written.update(ratio_view(col, results, out, figures))
    ct = cells_table(col)
    ct.to_csv(out / "cells.csv", index=False)
    (out / "cells.md").write_text(cells_markdown(col, ct))
    written["cells.md"] = out / "cells.md"
    fl = results[col.groups[0].key]["findings"] if len(col.groups) == 1 else [
        (ok, f"[{g.label}] {text}") for g in col.groups for ok, text in results[g.key]["findings"]]
    return {"written": written, "findings": fl, "collection": col,
            "groups": {g.label: results[g.key] for g in col.groups}}


USAGE = """usage: hrcsim report DIR [--out OUT] [--no-figures]

  DIR     a sweep folder (hrcsim sweep ... out=DIR, or hydra.sweep.dir of hrcsim run -m)
  --out   where to write (default: DIR)
"""


def main(args: list[str]) -> int:
    from hrcsim import cli

    if not args or args[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0
    out, figures, rest = None, True, []
    it = iter(args)
    for a in it:
        if a == "--out":
            out = next(it, None)
            if out is None:
                cli._fail("report: --out needs a folder")
        elif a.startswith("--out="):
            out = a.split("=", 1)[1]
        elif a == "--no-figures":
            figures = False
        elif a.startswith("-"):
            cli._fail(f"report: unknown option {a!r}\n{USAGE}")
        else:
            rest.append(a)
    if len(rest) != 1:
        cli._fail(f"report: one sweep folder expected\n{USAGE}")
    try:
        r = build(rest[0], out, figures)
    except ReportError as exc:
        cli._fail(str(exc))
    col = r["collection"]
    print(f"hrcsim report: {len(col.cells)} cells from {col.root}"
          + (f" in {len(col.groups)} groups, reported apart" if len(col.groups) > 1 else ""))
    for f, why in col.skipped:
        print(f"  left out {f}: {why}", file=sys.stderr)
    for f, kept in col.duplicates:
        print(f"  left out {f}: same config as {kept}", file=sys.stderr)
    for ok, text in r["findings"]:
        print(f"  {_verdict(ok).strip('*'):15s} {text.split('. Ours')[0].split(':')[0]}")
    for k, p in r["written"].items():
        print(f"  wrote {p}")
    return 0
