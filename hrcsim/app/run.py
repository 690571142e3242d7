"""``hrcsim run``: one cell of N synthetic humans (or the study population), summary and Parquet."""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path

import pandas as pd

from hrcsim import stats
from hrcsim.app import output, progress
from hrcsim.app.configs import prepare
from hrcsim.config import shard_span
from hrcsim.model import task
from hrcsim.run import health, manifest, population, results, simulate

# metric -> (its unit, digits): counts per episode, or seconds of sim time
SUMMARY_METRICS = {
    "n_human_errors": ("errors", 2),
    "n_assigned_to_human": ("subtasks", 2),
    "n_assigned_to_robot": ("subtasks", 2),
    "makespan": ("s", 1),
}


def drift_text(cell) -> str:
    """`` drift: at 0.5 of the spots p_follow -> 0.9`` for a human who changes (human.drift), else ''."""
    if cell.drift_at is None:
        return ""
    to = [f"{k} -> {v:g}" for k, v in (("p_follow", cell.p_follow_after), ("p_error", cell.p_error_after))
          if v is not None]
    return f" drift: at {cell.drift_at:g} of the spots placed {', '.join(to)}"


def summary_lines(df) -> list[str]:
    """The run's summary: per metric, ``mean [95% CI] unit`` over the episodes."""
    lines = [f"  {'mean [95% CI] of ' + str(len(df)) + ' episodes':22s}"]
    for metric, (unit, digits) in SUMMARY_METRICS.items():
        lines.append(f"  {metric:22s} {stats.fmt_ci(df[metric], digits)} {unit}")
    return lines


def timing_line(r) -> str:
    """Where a run's wall time went, and how many decisions were solved or cached."""
    t = r.timing
    return (
        f"wall {t.total_s:.1f} s: stepping {t.stepping_s:.1f} s, planning {t.planning_s:.1f} s, "
        f"transfer {t.transfer_s:.2f} s, compile {t.compile_s:.1f} s, rest {t.rest_s:.1f} s; "
        f"{t.rounds} rounds, {t.decisions} decisions, {r.pool['solved']} solved{health.fallback_note(r.pool)}, "
        f"{r.pool['cache_hits']} cache hits; {r.sharding.get('devices', 1)} device(s)"
    )


def written(result) -> list[Path]:
    """The Parquet files a streamed run wrote (episodes, trajectories, actions)."""
    return [Path(result.files[k]) for k in ("episodes", "trajectories", "actions") if k in result.files]


def out_dir(obj) -> Path:
    """``out``, or Hydra's run folder when ``out`` is not set."""
    if obj.out:
        return Path(obj.out)
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def cell_dir(obj) -> Path:
    """The folder of this cell: ``out``, or Hydra's job folder; in a multirun, ``out/<job subdir>``."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if obj.out and HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN:
        return Path(obj.out) / Path(HydraConfig.get().runtime.output_dir).name
    return out_dir(obj)


def job_overrides() -> list[str]:
    from hydra.core.hydra_config import HydraConfig

    return list(HydraConfig.get().overrides.task) if HydraConfig.initialized() else []


def simulate_to(obj, cells, n, out: Path, table=None):
    """``simulate`` streaming its records to ``out``, with a progress bar of its episodes (``table``: only these episodes)."""
    out.mkdir(parents=True, exist_ok=True)
    with progress.Episodes(quiet=obj.quiet) as bar:
        return simulate.simulate(obj, cells, n, progress=bar, stream=out, table=table)


def shard_record(obj) -> dict:
    """The manifest's ``shard`` entry of a sharded cell: which part, which episodes (``config.shard_span``)."""
    lo, hi = shard_span(obj.shard, obj.n_humans)
    i, k = (int(x) for x in obj.shard.split("/"))
    return {"i": i, "k": k, "lo": lo, "hi": hi}


def folder_label(obj, folder: Path) -> str:
    """How a message names the output folder: by the key that chose it."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    multirun = HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN
    if obj.out:
        return f"out={obj.out} (its cell folder {folder.name})" if multirun else f"out={obj.out}"
    return f"the cell folder {folder}" if multirun else f"hydra.run.dir={folder}"


def run_cell(cfg) -> None:
    """Run the configured cell into its folder, unless a verified manifest says it is done.

    The folder is checked, locked and guarded first (``hrcsim.app.output``): not writable, in use
    by another command, or holding another config's cell (without ``overwrite=true``) is refused."""
    with claimed(cfg, "run") as (obj, out, cfg_dict, claim):
        _run_cell(obj, cfg_dict, out, claim)


@contextmanager
def claimed(cfg, command: str):
    """``(obj, folder, config dict, claim)`` of a command that writes one folder: the config checked,
    then the folder checked, locked and guarded (``hrcsim.app.output``) while the block runs."""
    obj = prepare(cfg)
    output.raise_if_refused()
    out = cell_dir(obj)
    cfg_dict = manifest.config_dict(cfg)
    with output.claim(out, folder_label(obj, out), command, cfg_dict, overwrite=obj.overwrite) as claim:
        yield obj, out, cfg_dict, claim


def _run_cell(obj, cfg_dict, out: Path, claim) -> None:
    verdict = manifest.verify(out, manifest.config_hash(cfg_dict))
    if verdict.ok:
        print(f"hrcsim run: {out} is complete (manifest verified), skipped; its numbers "
              f"(run {verdict.manifest.get('created')}):")
        for line in summary_lines(pd.read_parquet(out / "episodes.parquet")):
            print(line)
        return
    note = claim.note()  # another config's results replaced (overwrite=true), or an unfinished run's files
    if note:
        print(f"hrcsim run: {note}")
    elif verdict.manifest is not None or verdict.reason != "no manifest":
        print(f"hrcsim run: recomputing {out}: {verdict.reason} (same config; its files are replaced)")
    manifest.clear(out)
    claim.remove_replaced()
    t0 = time.perf_counter()
    manifest.code_record()  # the source as loaded, before a long simulation
    if obj.population.kind == "study":
        return _run_study_population(obj, cfg_dict, out, t0)
    cell = population.cell_from_config(obj.human, obj.planner)
    print(
        f"hrcsim run: planner={cell.planner} p_follow={cell.p_follow} p_error={cell.p_error}{drift_text(cell)} "
        f"pattern={obj.scenario.pattern} dynamics={obj.dynamics.name} N={obj.n_humans} seed={obj.seed}"
    )
    table, extra = None, {}
    if obj.shard is not None:  # part of the cell: these episodes of the whole cell's table
        part = shard_record(obj)
        extra = {manifest.SHARD_KEY: part}
        table = population.rows(population.episodes([cell], obj.n_humans), part["lo"], part["hi"])
        print(f"  shard {obj.shard}: episodes {part['lo']} to {part['hi'] - 1} of {obj.n_humans} "
              f"(hrcsim merge joins the {part['k']} shards)")
    r = simulate_to(obj, [cell], obj.n_humans, out, table)
    df = r.episodes
    for line in summary_lines(df):
        print(line)
    counts = df.status.value_counts()
    print("  status: " + ", ".join(f"{s}={int(counts.get(s, 0))}" for s in (*task.STATUS_NAMES[1:], health.STATUS_ROUND_CAP)))
    print("  " + timing_line(r))
    h = health.assess(obj, df)  # fallback plans, wall-clock-limited plans, episodes that did not end
    for line in h.lines():
        print("  " + line)
    paths = written(r)
    for p in paths:
        print(f"  wrote {p}")
    m = manifest.write(
        out, cfg_dict, paths, cell=asdict(cell), overrides=job_overrides(),
        wall_s=round(time.perf_counter() - t0, 3),
        extra=extra | {"timing": asdict(r.timing) | {"rest_s": r.timing.rest_s}, "sharding": r.sharding}
        | h.manifest_extra(cfg_dict),
    )
    print(f"  wrote {m}")
    h.raise_if_degraded("run", out)


def _run_study_population(obj, cfg_dict, out: Path, t0: float) -> None:
    """``population=study``: humans fitted to the real sessions, per pattern, compared with them."""
    from hrcsim.userstudy import compare

    print(
        f"hrcsim run: population=study ({compare.study_dir(obj)}), planner={obj.planner.name}, "
        f"patterns={list(obj.population.patterns)}, N={obj.n_humans} per pattern, robot.durations="
        f"{obj.robot.durations}, seed={obj.seed}"
    )
    with progress.Episodes(quiet=obj.quiet) as bar:
        episodes, traj, actions, cmp = compare.run(obj, obj.planner, progress=bar)
    table = compare.markdown(cmp)
    print(table)
    failed = compare.failures(cmp)
    verdict = ("  failing: " + "; ".join(failed)) if failed else "  every compared statistic passes"
    print(f"  check: simulated mean inside the real 95% CI; KS p > {compare.KS_ALPHA} for "
          f"{', '.join(compare.KS_TESTED)}\n{verdict}")
    h = health.assess(obj, episodes)
    for line in h.lines():
        print("  " + line)
    out.mkdir(parents=True, exist_ok=True)
    paths = [
        results.write_parquet(episodes, out / "episodes.parquet"),
        results.write_parquet(traj, out / "trajectories.parquet"),
        results.write_parquet(actions, out / "actions.parquet"),
        results.write_parquet(cmp, out / "study_comparison.parquet"),
    ]
    (out / "study_comparison.md").write_text(
        "# Simulated study population vs the real dev sessions\n\n" + table + "\n\n" + verdict.strip() + "\n"
    )
    k = obj.population.held_out_folds
    if k:
        print(f"  held out: {k} folds of the participants (fitted and calibrated on the others; shifts "
              f"{list(compare.SHIFT_GRID)})")
        with progress.Episodes(quiet=obj.quiet) as bar:
            held, held_eps = compare.held_out(obj, obj.planner, int(k), progress=bar)
        held_table = compare.markdown(held)
        print(held_table)
        held_failed = compare.failures(held)
        held_verdict = (f"  held out: {int(held.passes.sum())} of {len(held)} checks pass"
                        + ("; failing: " + "; ".join(held_failed) if held_failed else "")
                        + f"\n  the training sessions themselves in place of the simulated humans: "
                        f"{int(held.train_passes.sum())} of {len(held)} pass")
        print(held_verdict)
        for line in health.assess(obj, held_eps).lines():
            print("  held out: " + line)
        h = health.assess(obj, pd.concat([episodes, held_eps], ignore_index=True))  # the run's: fit and folds
        paths.append(results.write_parquet(held, out / "study_heldout.parquet"))
        (out / "study_heldout.md").write_text(
            f"# Simulated study population vs held-out dev sessions ({k} folds)\n\n" + held_table + "\n\n"
            + held_verdict.strip() + "\n"
        )
    for p in paths:
        print(f"  wrote {p}")
    m = manifest.write(out, cfg_dict, paths, cell={"population": "study"}, overrides=job_overrides(),
                       wall_s=round(time.perf_counter() - t0, 3), extra=h.manifest_extra(cfg_dict))
    print(f"  wrote {m}")
    h.raise_if_degraded("run", out)
