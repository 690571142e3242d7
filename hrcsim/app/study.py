"""``hrcsim study``: the paper's 9 human cells x 3 planners in one batch, printed as tables."""

from __future__ import annotations

from hrcsim.app import output
from hrcsim.app.configs import compose_planner
from hrcsim.app.run import claimed, out_dir, simulate_to, timing_line, written
from hrcsim.paper import cells as paper_cells
from hrcsim.run import health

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
    note = claim.note()  # another config's results replaced (overwrite=true), or an unfinished run's files
    if note:
        print(f"hrcsim study: {note}")
    claim.remove_replaced()
    planners = {name: compose_planner(name) for name in obj.study.planners}
    cells = paper_cells.cells(obj.study, planners, obj.human)
    print(
        f"hrcsim study: {len(cells)} cells x {obj.n_humans} humans, pattern={obj.scenario.pattern}, "
        f"dynamics={obj.dynamics.name}, seed={obj.seed}",
        flush=True,
    )
    r = simulate_to(obj, cells, obj.n_humans, out)
    df = r.episodes
    print()
    for metric, title, digits in TABLES:
        print(paper_cells.markdown(paper_cells.table(df, metric, digits), title))
        print()
    counts = df.status.value_counts()
    print("status: " + ", ".join(f"{k}={int(v)}" for k, v in counts.items()))
    print(timing_line(r))
    h = health.assess(obj, df)  # fallback plans, wall-clock-limited plans, episodes that did not end
    for line in h.lines():
        print(line)
    for p in written(r):
        print(f"wrote {p}")
    print(f"wrote {output.write_record(out, 'study', cfg_dict, written(r))}")  # last: the study is finished
    h.raise_if_degraded("study", out_dir(obj), with_manifest=False)
