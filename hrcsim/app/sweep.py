"""``hrcsim sweep FILE``: every cell of a sweep file through Hydra's multirun, resumable.

The sweep file, its cells and their names are ``hrcsim.paper.sweep``'s; this module runs
them: one Hydra multirun per grid of the task it is given (``hrcsim run``'s cell task),
a progress bar of the cells on stderr, ``sweep.json`` with the cells and the wall time.
"""

from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from pathlib import Path

from hrcsim.app import interrupts, output, progress
from hrcsim.app.run import run_cell
from hrcsim.config import conf_dir
from hrcsim.paper.sweep import RESOLVER, SWEEP_JSON, Cell, hydra_value, load_spec, plan
from hrcsim.run import manifest

PROGRESS_POLL_S = 1.0  # how often the cells' manifests are looked at


def _fmt_s(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else (f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


class Progress(threading.Thread):
    """Watches the cells' manifests and moves a bar of cells done (``hrcsim.app.progress``).

    ``line()`` is the sweep's closing summary: cells done, episodes per second and an ETA."""

    def __init__(self, root: Path, cells: list[Cell], resumed: set, poll_s: float = PROGRESS_POLL_S,
                 quiet: bool = False):
        super().__init__(daemon=True)
        self.root, self.cells, self.resumed = root, cells, set(resumed)
        self.poll_s, self.quiet = poll_s, quiet
        self.t0 = time.time()
        self.done: set[str] = set()
        self._halt = threading.Event()
        self.bar = None

    def _scan(self) -> None:
        for c in self.cells:
            if c.name in self.done or c.name in self.resumed:
                continue
            p = self.root / c.name / "manifest.json"
            try:
                if p.stat().st_mtime < self.t0 - 1:
                    continue
                m = json.loads(p.read_text())
            except (OSError, ValueError):
                continue
            if m.get("config_hash") == c.config_hash:
                self.done.add(c.name)

    def _rate(self) -> tuple[int, int, float]:
        eps = sum(c.n_humans for c in self.cells if c.name in self.done)
        left = sum(c.n_humans for c in self.cells if c.name not in self.done and c.name not in self.resumed)
        dt = time.time() - self.t0
        return eps, left, eps / dt if dt > 0 else 0.0

    def line(self) -> str:
        total = len(self.cells)
        n_done = len(self.done) + len(self.resumed)
        eps, left, rate = self._rate()
        eta = left / rate if rate > 0 else float("nan") if left else 0.0
        return (
            f"[sweep] cells {n_done}/{total} done ({len(self.done)} computed, {len(self.resumed)} resumed), "
            f"{eps} episodes in {_fmt_s(time.time() - self.t0)}, {rate:.2f} episodes/s, ETA {_fmt_s(eta)}"
        )

    def tick(self) -> None:
        self._scan()
        if self.bar is not None:
            eps, _, rate = self._rate()
            self.bar.bar.set_postfix_str(f"{len(self.resumed)} resumed, {rate:.1f} episodes/s", refresh=False)
            self.bar.set(len(self.done) + len(self.resumed))

    def start(self) -> None:
        self.bar = progress.Bar(len(self.cells), "sweep cells", "cell", self.quiet)  # before a cell's own bar
        self.bar.set(len(self.resumed))
        super().start()

    def run(self) -> None:
        while not self._halt.wait(self.poll_s):
            self.tick()

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=5)
        self.tick()
        if self.bar is not None:
            self.bar.close()


def _write_json(path: Path, d: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(d, indent=1, default=str) + "\n")
    os.replace(tmp, path)


def task_cell(cfg) -> None:
    """The Hydra task of a sweep's cells when none is given: ``hrcsim run``'s."""
    run_cell(cfg)


def _launch(overrides: list[str], task) -> None:
    """One Hydra multirun of ``task`` with these overrides, in this process."""
    import hydra
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    argv = sys.argv
    sys.argv = ["hrcsim sweep", "--multirun", *overrides]
    try:
        hydra.main(config_path=conf_dir(), config_name="config", version_base="1.3")(task)()
    finally:
        sys.argv = argv
        GlobalHydra.instance().clear()


def run_sweep(file: str, overrides: list[str], out: str | None = None, dry: bool = False, task=task_cell,
              command: list[str] | None = None, trusted: bool = False) -> str:
    """Run (or with ``dry``, list) the cells of the sweep file ``file``; the sweep's status.

    ``task`` is the Hydra task each cell runs (a module-level function: the launcher may
    pickle it). A cell whose manifest verifies is skipped, so re-running resumes. The sweep
    folder is checked and locked first, and a cell folder holding another config's results is
    refused unless ``overwrite=true`` (``hrcsim.app.output``).
    """
    spec = load_spec(file, trusted)
    grids, cells, varying = plan(spec, overrides)
    ns = sorted({c.n_humans for c in cells})
    root = Path(out) if out else Path("results") / "sweeps" / (f"{spec.name}_n{ns[0]}" if len(ns) == 1 else spec.name)
    root = root.resolve()
    done = {c.name for c in cells if manifest.verify(root / c.name, c.config_hash)}
    subdir = "${" + RESOLVER + ":" + ",".join(varying) + "}"
    extra = [f"hydra.sweep.dir={hydra_value(str(root))}", f"hydra.sweep.subdir={subdir}"]
    print(
        f"hrcsim sweep {spec.name}: {len(cells)} cells in {len(grids)} multirun(s) -> {root}"
        + (f"; {len(done)} already done, skipped" if done else ""),
        flush=True,
    )
    if dry:
        for c in cells:
            print(f"  {'done ' if c.name in done else 'to do'}  {c.name:40s} {' '.join(c.overrides)}")
        for g in grids:
            print("  multirun: " + " ".join(g + extra))
        return "dry-run"
    label = f"out={out}" if out else f"the sweep folder {root}"
    with output.claim(root, label, "sweep"):
        _refuse_other_configs(root, cells, done, label)
        return _run(spec, file, overrides, command, grids, cells, varying, done, root, extra, task)


def _refuse_other_configs(root: Path, cells: list[Cell], done: set, label: str) -> None:
    """Refuse, before any cell runs, cell folders that hold another config's results (without overwrite=true)."""
    output.refuse_other_cells(root, [(c.name, c.config, c.config_hash) for c in cells
                                     if c.name not in done and not c.config.get("overwrite")], len(cells), label)


def _run(spec, file, overrides, command, grids, cells, varying, done, root: Path, extra, task) -> str:
    record = {
        "sweep": spec.name,
        "file": str(Path(file).resolve()),
        "description": spec.description,
        "command": command or ["hrcsim", "sweep", file, *overrides],
        "multiruns": grids,
        "varying": varying,
        "cells": [{"name": c.name, "config_hash": c.config_hash, "overrides": c.overrides, "n_humans": c.n_humans}
                  for c in cells],
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "status": "running",
        "resumed": sorted(done),
    }
    _write_json(root / SWEEP_JSON, record)
    quiet = any(o.replace(" ", "").lower() in ("quiet=true", "+quiet=true") for o in overrides)
    watch = Progress(root, cells, done, quiet=quiet)
    watch.start()
    t0 = time.time()
    status = "failed"
    try:
        for g in grids:
            _launch(g + extra, task)
        status = "finished"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        watch.stop()
        ok = [c.name for c in cells if manifest.verify(root / c.name, c.config_hash)]
        missing = [c.name for c in cells if c.name not in ok]
        if status == "finished" and missing:
            status = "incomplete"
        if missing and interrupts.caused_by_signal(sys.exc_info()[1]):
            status = "interrupted"  # a cell that a signal stopped, even where a library turned it into an error
        wall = time.time() - t0
        record.update(
            status=status, finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"), wall_s=round(wall, 1),
            computed=sorted(watch.done), missing=missing,
        )
        _write_json(root / SWEEP_JSON, record)
        print(watch.line(), file=sys.stderr, flush=True)
        print(
            f"hrcsim sweep {spec.name}: {status} in {_fmt_s(wall)} ({wall:.1f} s); {len(ok)}/{len(cells)} cells "
            f"verified" + (f"; missing: {', '.join(missing)}" if missing else "") + f"\n  hrcsim report {root}",
            flush=True,
        )
    return status
