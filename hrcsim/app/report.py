"""``hrcsim report DIR``: the tables, findings and figures of a sweep folder."""

from __future__ import annotations

import sys

from pathlib import Path

from hrcsim.app import output
from hrcsim.paper import report as paper_report
from hrcsim.paper.report.common import PE_LEVELS, PF_LEVELS, ReportError, small_n_note, verdict


def run_report(root: str, out: str | None = None, figures: bool = True) -> dict:
    """Build the report of the sweep folder ``root`` into ``out`` (default: ``root``) and say what it wrote.

    The folder written is checked and locked first (``hrcsim.app.output``): a file, an unwritable place or a
    folder that a running sweep holds is refused before anything is read or written."""
    if not Path(root).is_dir():
        raise ReportError(f"{root}: not a folder (hrcsim report DIR reads a sweep folder)")
    label = f"out={out}" if out else f"the report folder {root}"
    with output.claim(out or root, label, "report"):
        return _report(root, out, figures)


def _report(root: str, out: str | None, figures: bool) -> dict:
    r = paper_report.build(root, out, figures)
    col = r["collection"]
    print(f"hrcsim report: {len(col.cells)} cells from {col.root}"
          + (f" in {len(col.groups)} groups, reported apart" if len(col.groups) > 1 else ""))
    for f, why in col.skipped:
        print(f"  left out {f}: {why}", file=sys.stderr)
    for f, kept in col.duplicates:
        print(f"  left out {f}: same config as {kept}", file=sys.stderr)
    written = dict(r["written"])
    cells_md = written.pop("cells.md", None)
    if all(ok is None for ok, _ in r["findings"]):
        # not the paper's grid: its findings say nothing here; cells.md is this sweep's summary
        print(f"  every cell's means, 95% CIs and planner tests: {cells_md}")
        print(f"  (the paper's findings need its grid, P_follow {'/'.join(map(str, PF_LEVELS))} x "
              f"P_error {'/'.join(map(str, PE_LEVELS))} x its three planners: none is testable "
              "on these cells; findings.md and the table files say which cells they miss)")
    else:
        for ok, text in r["findings"]:
            print(f"  {verdict(ok).strip('*'):15s} {text.split('. Ours')[0].split(':')[0]}")
        print(f"  every cell's means, 95% CIs and planner tests: {cells_md}")
    small = small_n_note(col.cells)
    if small:
        print(f"  {small}")
    for p in written.values():
        print(f"  wrote {p}")
    return r
