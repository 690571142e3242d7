"""The ``hrcsim`` command: subcommands that each take Hydra overrides.

    hrcsim run [overrides]       one scenario cell, N humans, summary + Parquet
    hrcsim study [overrides]     the 9 human cells x 3 planners, printed tables
    hrcsim offline [overrides]   makespan-optimal allocation, as JSON
    hrcsim replay data=PATH out=PATH   real study sessions through the estimator
    hrcsim sweep FILE [overrides]      the cells of a sweep file (sweeps/*.yaml), resumable
    hrcsim report DIR                  tables, findings and figures of a sweep folder
    hrcsim render [overrides]    one episode: Gantt chart, beliefs, room pictures (frames/*.png, room.gif)

``run`` and ``study`` are Hydra applications (``--help``, ``-m``, ``--cfg``
work as usual); ``offline`` composes the same config without a run folder.
User errors (bad keys, values out of range) print one message and exit 2.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

USAGE = __doc__.split("\n\n")[1]
EXIT_USER_ERROR = 2


def conf_dir() -> str:
    """The Hydra config folder: ``$HRCSIM_CONF`` or the package's ``conf/``."""
    env = os.environ.get("HRCSIM_CONF")
    return str(Path(env).resolve()) if env else str(Path(__file__).resolve().parent / "conf")


def _fail(msg: str) -> None:
    print(f"hrcsim: {msg}", file=sys.stderr)
    sys.exit(EXIT_USER_ERROR)


def _prepare(cfg):
    """Typed config objects, validated; exits with a message on a user error."""
    import logging

    from omegaconf import OmegaConf

    logging.getLogger("jax").setLevel(logging.WARNING)

    from hrcsim import validate

    try:
        obj = OmegaConf.to_object(cfg)
        validate.check(obj)
    except validate.ConfigError as exc:
        _fail(str(exc))
    except Exception as exc:  # omegaconf validation errors name the key and the value
        if type(exc).__module__.startswith("omegaconf"):
            _fail(f"invalid configuration: {exc}")
        raise
    return obj


def _out_dir(obj) -> Path:
    if obj.out:
        return Path(obj.out)
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def _progress(done, total, elapsed):
    rate = done / elapsed if elapsed > 0 else float("nan")
    eta = (total - done) / rate if rate > 0 else float("nan")
    print(f"  {done}/{total} episodes, {rate:.1f} episodes/s, ETA {eta:.0f} s", file=sys.stderr, flush=True)


def _timing_line(r) -> str:
    t = r.timing
    return (
        f"wall {t.total_s:.1f} s: stepping {t.stepping_s:.1f} s, planning {t.planning_s:.1f} s, "
        f"transfer {t.transfer_s:.2f} s, compile {t.compile_s:.1f} s, rest {t.rest_s:.1f} s; "
        f"{t.rounds} rounds, {t.decisions} decisions, {r.pool['solved']} solved, "
        f"{r.pool['cache_hits']} cache hits; {r.sharding.get('devices', 1)} device(s)"
    )


def _written(result) -> list[Path]:
    """The Parquet files a streamed run wrote (episodes, trajectories, actions)."""
    return [Path(result.files[k]) for k in ("episodes", "trajectories", "actions") if k in result.files]


def _simulate(obj, cells, n, out: Path):
    """``simulate`` streaming its records to ``out``; a device count the machine lacks is a user error."""
    from hrcsim.run import simulate
    from hrcsim import validate

    out.mkdir(parents=True, exist_ok=True)
    try:
        return simulate.simulate(obj, cells, n, progress=None if obj.quiet else _progress, stream=out)
    except validate.ConfigError as exc:
        _fail(str(exc))


def _cell_dir(obj) -> Path:
    """The folder of this cell: ``out``, or Hydra's job folder; in a multirun, ``out/<job subdir>``."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if obj.out and HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN:
        return Path(obj.out) / Path(HydraConfig.get().runtime.output_dir).name
    return _out_dir(obj)


def _job_overrides() -> list[str]:
    from hydra.core.hydra_config import HydraConfig

    return list(HydraConfig.get().overrides.task) if HydraConfig.initialized() else []


def task_run(cfg) -> None:
    obj = _prepare(cfg)
    from hrcsim.run import manifest

    out = _cell_dir(obj)
    cfg_dict = manifest.config_dict(cfg)
    verdict = manifest.verify(out, manifest.config_hash(cfg_dict))
    if verdict.ok:
        print(f"hrcsim run: {out} is complete (manifest verified), skipped")
        return
    if verdict.manifest is not None or verdict.reason != "no manifest":
        print(f"hrcsim run: recomputing {out}: {verdict.reason}")
    manifest.clear(out)
    t0 = time.perf_counter()
    from hrcsim.run import population
    from hrcsim import stats
    from hrcsim.model import task

    manifest.code_record()  # the source as loaded, before a long simulation
    if obj.population.kind == "study":
        return _run_study_population(obj, cfg_dict, out, t0)
    cell = population.cell_from_config(obj.human, obj.planner)
    print(
        f"hrcsim run: planner={cell.planner} p_follow={cell.p_follow} p_error={cell.p_error} "
        f"pattern={obj.scenario.pattern} dynamics={obj.dynamics.name} N={obj.n_humans} seed={obj.seed}"
    )
    r = _simulate(obj, [cell], obj.n_humans, out)
    df = r.episodes
    for metric in ("n_human_errors", "n_assigned_to_human", "n_assigned_to_robot", "makespan"):
        print(f"  {metric:22s} {stats.fmt_ci(df[metric])}")
    counts = df.status.value_counts()
    print("  status: " + ", ".join(f"{s}={int(counts.get(s, 0))}" for s in task.STATUS_NAMES[1:]))
    print("  " + _timing_line(r))
    paths = _written(r)
    for p in paths:
        print(f"  wrote {p}")
    from dataclasses import asdict

    m = manifest.write(
        out, cfg_dict, paths, cell=asdict(cell), overrides=_job_overrides(),
        wall_s=round(time.perf_counter() - t0, 3),
        extra={"timing": asdict(r.timing) | {"rest_s": r.timing.rest_s}, "sharding": r.sharding},
    )
    print(f"  wrote {m}")


def _run_study_population(obj, cfg_dict, out: Path, t0: float) -> None:
    """``population=study``: humans fitted to the real sessions, per pattern, compared with them."""
    from hrcsim.run import manifest, results
    from hrcsim.userstudy import compare as study_sim

    print(
        f"hrcsim run: population=study ({study_sim.study_dir(obj)}), planner={obj.planner.name}, "
        f"patterns={list(obj.population.patterns)}, N={obj.n_humans} per pattern, robot.durations="
        f"{obj.robot.durations}, seed={obj.seed}"
    )
    episodes, traj, cmp = study_sim.run(obj, obj.planner, progress=None if obj.quiet else _progress)
    table = study_sim.markdown(cmp)
    print(table)
    out.mkdir(parents=True, exist_ok=True)
    paths = [
        results.write_parquet(episodes, out / "episodes.parquet"),
        results.write_parquet(traj, out / "trajectories.parquet"),
        results.write_parquet(cmp, out / "study_comparison.parquet"),
    ]
    (out / "study_comparison.md").write_text(
        "# Simulated study population vs the real dev sessions\n\n" + table + "\n"
    )
    for p in paths:
        print(f"  wrote {p}")
    m = manifest.write(out, cfg_dict, paths, cell={"population": "study"}, overrides=_job_overrides(),
                       wall_s=round(time.perf_counter() - t0, 3))
    print(f"  wrote {m}")


def task_render(cfg) -> None:
    """One episode of the configured cell: Gantt chart, beliefs, action log and room pictures (docs/render.md)."""
    obj = _prepare(cfg)
    pictures = obj.render.frames or obj.render.gif
    from hrcsim.pictures import render

    backend = ""
    if pictures:
        try:  # before anything imports mujoco: the GL backend is fixed at import
            backend = render.select_gl_backend()
        except render.RenderError as exc:
            _fail(str(exc))
    import numpy as np

    from hrcsim.run import population, results, simulate
    from hrcsim.model import scenario
    from hrcsim.pictures import timeline
    from hrcsim import validate

    cell = population.cell_from_config(obj.human, obj.planner)
    k = int(obj.episode_index)
    table = population.EpisodeTable(cell=np.array([0]), index=np.array([k]), cells=(cell,))
    try:
        r = simulate.simulate(obj, [cell], progress=None, table=table)
    except validate.ConfigError as exc:  # e.g. more devices than JAX sees
        _fail(str(exc))
    out = _out_dir(obj)
    out.mkdir(parents=True, exist_ok=True)
    e = r.episodes.iloc[0]
    title = (
        f"episode {k} (seed {obj.seed}): p_follow {cell.p_follow}, p_error {cell.p_error}, {cell.planner}, "
        f"pattern {obj.scenario.pattern}, {obj.dynamics.name} - {e.status}, makespan {e.t_end:.0f} s, "
        f"errors {e.n_human_errors}, assigned to human {e.n_assigned_to_human}"
    )
    timeline.gantt(r.actions, title, out / "gantt.png")
    timeline.beliefs(r.trajectories, e, out / "beliefs.png")
    acts = r.actions.assign(action=[timeline.label(a, b) for a, b in zip(r.actions.agent, r.actions.act)])
    acts.to_csv(out / "actions.csv", index=False)
    results.write_parquet(r.episodes, out / "episodes.parquet")
    print(title)
    for name in ("gantt.png", "beliefs.png", "actions.csv", "episodes.parquet"):
        print(f"  wrote {out / name}")
    if not pictures:
        return
    scen = scenario.build(obj.scenario, obj.robot, float(obj.planner.assumed_human_speed))
    try:
        pics = render.render_episode(
            r.actions, scen.colors, obj.scenario, float(e.speed), obj.render, out, backend=backend,
            robot_speed=getattr(obj.dynamics, "robot_speed_mps", None),
            red_light_zone_m=getattr(obj.dynamics, "red_light_zone_m", None),
        )
    except render.RenderError as exc:
        _fail(str(exc))
    period = pics.times[1] - pics.times[0] if len(pics.times) > 1 else 0.0
    print(f"  rendered {len(pics.times)} frames every {period:.2f} s of sim time up to {pics.times[-1]:.1f} s "
          f"(MuJoCo renderer, MUJOCO_GL={pics.backend or 'default'})")
    if pics.frames:
        print(f"  wrote {out / 'frames'}/frame_0000.png .. {pics.frames[-1].name}")
    if pics.gif:
        print(f"  wrote {pics.gif}")


def task_study(cfg) -> None:
    obj = _prepare(cfg)
    from hrcsim.paper import cells as study

    planners = {name: _compose_planner(name) for name in obj.study.planners}
    cells = study.cells(obj.study, planners, obj.human)
    print(
        f"hrcsim study: {len(cells)} cells x {obj.n_humans} humans, pattern={obj.scenario.pattern}, "
        f"dynamics={obj.dynamics.name}, seed={obj.seed}",
        flush=True,
    )
    r = _simulate(obj, cells, obj.n_humans, _out_dir(obj))
    df = r.episodes
    print()
    print(study.markdown(study.table(df, "n_human_errors"), "Mean human errors [95% CI]"))
    print()
    print(study.markdown(study.table(df, "n_assigned_to_human"), "Mean subtasks assigned to the human [95% CI]"))
    print()
    print(study.markdown(study.table(df, "makespan", 0), "Mean makespan, s [95% CI]"))
    print()
    counts = df.status.value_counts()
    print("status: " + ", ".join(f"{k}={int(v)}" for k, v in counts.items()))
    print(_timing_line(r))
    for p in _written(r):
        print(f"wrote {p}")


def _compose_planner(name: str):
    """A planner variant's config, composed inside the running Hydra app."""
    from hydra import compose
    from omegaconf import OmegaConf

    return OmegaConf.to_object(compose(config_name="config", overrides=[f"planner={name}"])).planner


def cmd_offline(args: list[str]) -> int:
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from hrcsim.planning import offline
    from hrcsim.model import scenario

    try:
        with initialize_config_dir(config_dir=conf_dir(), version_base="1.3"):
            cfg = compose(config_name="config", overrides=args)
    except (HydraException, OmegaConfBaseException) as exc:
        _fail(str(exc))
    obj = _prepare(cfg)
    scen = scenario.build(obj.scenario, obj.robot, float(obj.planner.assumed_human_speed))
    print(json.dumps(offline.offline_allocation(scen, float(obj.human.speed), obj.solver)))
    return 0


def cmd_replay(args: list[str]) -> int:
    from hrcsim.userstudy import replay, data as study_data

    try:
        replay.main_replay(args)
    except (ValueError, study_data.StudyDataError, FileNotFoundError) as exc:
        _fail(str(exc))
    return 0


def _hydra_app(fn):
    import hydra

    return hydra.main(config_path=conf_dir(), config_name="config", version_base="1.3")(fn)


EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt:
        # Every table goes to a temp file renamed only when complete, and a cell's manifest
        # is written last: what an interrupt leaves is either finished or recomputed next time.
        print("hrcsim: interrupted; no partial result file was written (a cell without a verified "
              "manifest.json is recomputed when the command is run again)", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED


def _main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print("usage: hrcsim <command> [hydra overrides]\n\n" + USAGE)
        return 0
    sub, rest = argv[0], argv[1:]
    from hrcsim import config

    config.register()
    if sub == "offline":
        return cmd_offline(rest)
    if sub == "replay":
        return cmd_replay(rest)
    if sub == "sweep":
        from hrcsim.paper import sweep

        return sweep.main(rest)
    if sub == "report":
        from hrcsim.paper import report

        return report.main(rest)
    apps = {"run": task_run, "study": task_study, "render": task_render}
    if sub not in apps:
        _fail(f"unknown command {sub!r}; commands: offline, replay, report, sweep, {', '.join(apps)}")
    sys.argv = [f"hrcsim {sub}"] + rest
    _hydra_app(apps[sub])()
    return 0


if __name__ == "__main__":
    sys.exit(main())
