"""``hrcsim study``: the paper's 9 human cells x 3 planners in one batch, printed as tables.

The batch runs in one ``simulate`` call (so the round functions and the plan cache serve every
cell); its records are then written as a sweep writes them, one folder per cell named as a
sweep names it (``pf0.3_pe0.1_adaptive/``) with ``episodes``, ``trajectories`` and ``actions``
Parquet files and a ``manifest.json``, so that ``hrcsim report OUT`` reads a study as it reads
a sweep.
"""

from __future__ import annotations

import dataclasses
import shutil
import time
from pathlib import Path

import numpy as np
import pandas as pd

from hrcsim.app import output
from hrcsim.app.configs import compose_planner
from hrcsim.app.run import claimed, out_dir, simulate_to, timing_line
from hrcsim.paper import cells as paper_cells
from hrcsim.paper import sweep as sweep_names
from hrcsim.run import health, manifest, results

BATCH_DIR = ".study-batch"  # the batch's streamed tables, split into the cell folders and removed

TABLES = (
    ("n_human_errors", "Human errors per episode (count): mean [95% CI]", 2),
    ("n_assigned_to_human", "Subtasks assigned to the human per episode (count): mean [95% CI]", 2),
    ("makespan", "Makespan (s): mean [95% CI]", 0),
)


def run_study(cfg) -> None:
    """The study into its folder, checked, locked and guarded first (``hrcsim.app.output``)."""
    with claimed(cfg, "study") as (obj, out, cfg_dict, claim):
        _run_study(obj, cfg_dict, out, claim)


def _run_study(obj, cfg_dict, out, claim) -> None:
    planners = {name: compose_planner(name) for name in obj.study.planners}
    cells = paper_cells.cells(obj.study, planners, obj.human)
    cfgs = [cell_config(cfg_dict, c, planners[c.planner]) for c in cells]  # what each cell runs with
    names = [sweep_names.cell_name(d) for d in cfgs]
    if not obj.overwrite:  # a cell folder of another config (a sweep's, an earlier study's) is never replaced silently
        output.refuse_other_cells(out, [(n, d, manifest.config_hash(d)) for n, d in zip(names, cfgs)],
                                  len(cells), claim.label)
    note = claim.note()  # another config's results replaced (overwrite=true), or an unfinished run's files
    if note:
        print(f"hrcsim study: {note}")
    claim.remove_replaced()
    print(
        f"hrcsim study: {len(cells)} cells x {obj.n_humans} humans, pattern={obj.scenario.pattern}, "
        f"dynamics={obj.dynamics.name}, seed={obj.seed}",
        flush=True,
    )
    manifest.code_record()  # the source as loaded, before a long simulation
    t0 = time.perf_counter()
    batch = out / BATCH_DIR
    r = simulate_to(obj, cells, obj.n_humans, batch)
    df = r.episodes
    print()
    for metric, title, digits in TABLES:
        print(paper_cells.markdown(paper_cells.table(df, metric, digits), title))
        print()
    counts = df.status.value_counts()
    print("status: " + ", ".join(f"{k}={int(v)}" for k, v in counts.items()))
    print(timing_line(r))
    # fallback plans, wall-clock-limited plans, episodes that did not end; timed-out and stuck ones per cell
    h = health.assess(obj, df, unfinished=False)
    cell_health = [health.assess(obj, df[df["cell"].to_numpy() == k]) for k in range(len(cells))]
    for name, hc in zip(names, cell_health):
        h.problems += [f"cell {name}: {p}" for p in hc.problems if p not in h.problems]
        h.warnings += [f"cell {name}: {w}" for w in hc.warnings if w not in h.warnings]
    for line in h.lines():
        print(line)
    files = write_cells(out, batch, cells, cfgs, names, cell_health, time.perf_counter() - t0)
    shutil.rmtree(batch)
    print(f"wrote {len(cells)} cell folders (episodes, trajectories, actions, manifest.json) into {out}")
    print(f"wrote {output.write_record(out, 'study', cfg_dict, files)}")  # last: the study is finished
    print(f"  hrcsim report {out}")
    h.raise_if_degraded("study", out_dir(obj), with_manifest=False)


# The keys of a planner variant (conf/planner/*.yaml) that a study cell takes from its variant; every
# other planner key is the study's own (its scenario preset and planner.* overrides), as the batch ran it.
VARIANT_KEYS = ("name", "adaptive", "fixed_p_f", "fixed_p_e", "oracle")


def cell_config(cfg_dict: dict, cell, planner_cfg) -> dict:
    """The config one cell of the study ran with: the study's, with the cell's human levels and its
    planner variant's keys (``VARIANT_KEYS``) over the study's planner section."""
    variant = dataclasses.asdict(planner_cfg) if dataclasses.is_dataclass(planner_cfg) else dict(planner_cfg)
    planner = {**cfg_dict["planner"], **{k: variant[k] for k in VARIANT_KEYS}}
    return {**cfg_dict, "human": {**cfg_dict["human"], "p_follow": cell.p_follow, "p_error": cell.p_error},
            "planner": planner}


def write_cells(out: Path, batch: Path, cells, cfgs: list, names: list, cell_health, wall_s: float) -> list:
    """Split the batch's tables into one folder per cell (``names``) with its manifest (its config ``cfgs``
    and its health); the files written."""
    episodes = pd.read_parquet(batch / "episodes.parquet")
    tables = {k: pd.read_parquet(batch / f"{k}.parquet") for k in ("trajectories", "actions")}
    files = []
    for k, (cell, cfg, folder) in enumerate(zip(cells, cfgs, names)):
        d = out / folder
        d.mkdir(parents=True, exist_ok=True)
        rows = np.flatnonzero(episodes["cell"].to_numpy() == k)
        new_row = pd.Series(np.arange(len(rows)), index=rows)  # the batch's row -> the cell's row
        paths = [results.write_parquet(episodes.iloc[rows].reset_index(drop=True), d / "episodes.parquet")]
        for name, t in tables.items():
            part = t[t["row"].isin(rows)].reset_index(drop=True)
            part["row"] = new_row.loc[part["row"].to_numpy()].to_numpy()
            paths.append(results.write_parquet(part, d / f"{name}.parquet"))
        ov = [f"human.p_follow={cell.p_follow}", f"human.p_error={cell.p_error}", f"planner={cell.planner}"]
        paths.append(manifest.write(d, cfg, paths, cell=dataclasses.asdict(cell), overrides=ov,
                                    wall_s=round(wall_s, 3), extra={"study_cell": k, **cell_health[k].manifest_extra(cfg)}))
        files += paths
    return files
