"""The report of a sweep folder: the paper's Tables III and IV from our cells, how many of the paper's
means fall inside our 15-run intervals, its five qualitative findings and the figures.

``build(root, out=None, figures=True)`` writes it (the CLI's ``hrcsim report DIR`` calls it and
turns ``ReportError`` into a message). Written into ``out`` for one group of cells, or into
``groups/<group>/`` for each of several (with an index at the top):

* ``table3.md`` / ``.tex``: mean human errors, ``table4.md`` / ``.tex``: mean subtasks the robot
  assigned to the human, each with the tests of the non-adaptive planners against the adaptive one;
* ``paper_match.md`` / ``.csv``: the paper's means inside our 15-run intervals, the cells outside;
* ``findings.md``: the world and options of the cells, the paper's findings, each reproduced or not;
* ``figures/*.png``: beliefs, cumulative assignments, the per-color split, the table means, drift.

Always at the top: ``cells.md`` and ``cells.csv``, and, when groups differ in
``scenario.robot_time_ratio``, ``findings_by_time_ratio.md`` and its figure.

The modules, by job (each may import only those above it; statistics come from ``hrcsim.stats``,
Markdown tables from ``hrcsim.tables``):

* ``common``: levels, planners, labels, number formatting, ``ReportError``;
* ``collect``: cells, groups, table cells, world and options;
* ``match``: the paper's values, 15-run intervals, ``paper_match`` and its counts;
* ``tables``: Tables III / IV in Markdown and LaTeX with their tests, the cells table;
* ``findings``: the five findings; ``figures``: the figures of one group;
* ``ratio``: the time-ratio view; ``build``: ``build`` and the index of several groups.

May import: ``hrcsim.run`` and below, ``hrcsim.stats``, ``hrcsim.tables``, ``hrcsim.paper.cells`` and
``hrcsim.paper.sweep``; never ``hrcsim.app`` or ``hrcsim.cli``.

``report.build`` and ``report.collect`` are the functions, not the modules of those names: import
from the modules with ``from hrcsim.paper.report.collect import ...``.
"""
from __future__ import annotations

from hrcsim.paper.report.build import build, report_group
from hrcsim.paper.report.collect import (Cell, Collection, Group, collect, group_cells, pool_key, table_cells,
                                         world_options)
from hrcsim.paper.report.common import ADAPTIVE, NONADAPTIVE, PE_LEVELS, PF_LEVELS, PLANNERS, ReportError
from hrcsim.paper.report.figures import step_on_grid
from hrcsim.paper.report.match import paper_match, run_interval
from hrcsim.paper.report.tables import comparisons

__all__ = ["ADAPTIVE", "NONADAPTIVE", "PE_LEVELS", "PF_LEVELS", "PLANNERS", "Cell", "Collection", "Group",
           "ReportError", "build", "collect", "comparisons", "group_cells", "paper_match", "pool_key",
           "report_group", "run_interval", "step_on_grid", "table_cells", "world_options"]
