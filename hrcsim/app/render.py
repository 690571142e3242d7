"""``hrcsim render``: one episode of the configured cell as a Gantt chart, beliefs, action log and
room pictures (docs/render.md)."""

from __future__ import annotations

from pathlib import Path

from hrcsim.app import output, progress
from hrcsim.app.run import claimed


def run_render(cfg) -> None:
    """Render into the folder, checked, locked and guarded first (``hrcsim.app.output``)."""
    with claimed(cfg, "render") as (obj, out, cfg_dict, claim):
        note = claim.note()  # another config's pictures replaced (overwrite=true), or an unfinished run's files
        if note:
            print(f"hrcsim render: {note}")
        claim.remove_replaced()
        files = _render(obj, out)
        print(f"  wrote {output.write_record(out, 'render', cfg_dict, files)}")  # last: the render is finished


def _render(obj, out: Path) -> list[Path]:
    """Simulate and draw the episode into ``out``; the files written."""
    pictures = obj.render.frames or obj.render.gif
    from hrcsim.pictures import render

    world = str(obj.scenario.name)
    if pictures and world != "kitting":
        # The room pictures are of the kitting room's scene; another world's episode would be drawn in it.
        raise render.RenderError(
            f"scenario={world}: the room pictures draw the kitting room only, not the {world} world this episode "
            "runs in; allowed: scenario=kitting, or render.frames=false render.gif=false (the Gantt chart, the "
            "beliefs and the action log of this episode)")
    backend = render.select_gl_backend() if pictures else ""  # before mujoco is imported: GL is fixed then
    import numpy as np

    from hrcsim.model import scenario
    from hrcsim.pictures import timeline
    from hrcsim.run import population, results, simulate

    cell = population.cell_from_config(obj.human, obj.planner)
    k = int(obj.episode_index)
    table = population.EpisodeTable(cell=np.array([0]), index=np.array([k]), cells=(cell,))
    with progress.Episodes(quiet=obj.quiet) as bar:
        r = simulate.simulate(obj, [cell], progress=bar, table=table)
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
    files = [out / name for name in ("gantt.png", "beliefs.png", "actions.csv", "episodes.parquet")]
    for f in files:
        print(f"  wrote {f}")
    if not pictures:
        return files
    scen = scenario.build(obj.scenario, obj.robot, float(obj.planner.assumed_human_speed))
    trace = _mjx_trace(obj, cell, k, r.actions) if obj.dynamics.name == "mjx" else None
    with progress.Steps("render frames", "frame", obj.quiet) as bar:
        pics = render.render_episode(
            r.actions, scen.colors, obj.scenario, float(e.speed), obj.render, out, backend=backend,
            robot_speed=obj.dynamics.robot_speed_mps,
            red_light_zone_m=obj.dynamics.red_light_zone_m,
            trace=trace, progress=bar,
        )
    period = pics.times[1] - pics.times[0] if len(pics.times) > 1 else 0.0
    print(f"  rendered {len(pics.times)} frames every {period:.2f} s of sim time up to {pics.times[-1]:.1f} s "
          f"(MuJoCo renderer, MUJOCO_GL={pics.backend or 'default'}); agents drawn from: {pics.source}")
    if pics.frames:
        print(f"  wrote {out / 'frames'}/frame_0000.png .. {pics.frames[-1].name}")
    anims = [Path(p) for p in (pics.gif, pics.mp4) if p]
    for p in anims:
        print(f"  wrote {p}")
    return files + [Path(f) for f in pics.frames] + anims


def _mjx_trace(obj, cell, k: int, actions):
    """The episode's MJX positions, recorded by a traced rollout that must give the batch run's action log."""
    import pandas as pd

    from hrcsim.pictures import trace as trace_lib

    tr = trace_lib.trace_episode(obj, cell, k)
    try:
        pd.testing.assert_frame_equal(tr.actions.reset_index(drop=True), actions.reset_index(drop=True))
    except AssertionError as exc:
        raise RuntimeError(f"the traced rollout of episode {k} is not the simulated episode: {exc}") from None
    print(f"  recorded the MJX positions of episode {k}: {len(tr.t)} steps to {tr.t[-1]:.1f} s")
    return tr
