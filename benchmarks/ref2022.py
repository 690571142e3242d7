"""The 2022 simulator run on the paper's grid, headless: the yardstick of hrcsim's sim2022 world.

    python -m benchmarks ref2022 --code DIR [--runs 20] [--jobs N] [--variants adaptive,nonadaptive_e0,...]
        [--cells 0.3:0.8,0.6:0.4] [--first-seed 0] [--budget-s S] --label NAME [--out-dir DIR]

DIR is a checkout of ``aslali/lead-follow-cobot-simulation`` (its files; a bare git folder works too:
its HEAD is unpacked). Each episode runs in its own process (``benchmarks/ref2022_episode.py`` says what
is put around the 2022 code), at most ``--jobs`` at a time (default: the cores, one episode per core:
the 2022 agents move in scaled wall time, so a loaded core slows its solver and its humans wait longer).
Writes, under ``--out-dir/LABEL`` (default ``hrcsim/paper/data/ref2022``):

* ``episodes.csv``: one row per episode (hrcsim's column names where they mean the same; ``status``
  done / crash / timeout, the failure text of a crash);
* ``solves.csv.gz``: every MILP solve (episode, problem, wall s, PuLP status, time limit hit);
* ``run.json``: the 2022 code's commit, the machine (cores, load before and after, python, PuLP and
  HiGHS versions), the options and the wall time.

``--budget-s`` stops starting episodes after that many seconds (those started finish), so that a run
fits a time slot; the episodes not run are listed in run.json. ``combine`` joins runs of one machine and
set-up (``python -m benchmarks ref2022 combine --label NAME PART_DIR...``). hrcsim's ``report`` compares a sim2022
report's cells with every such run (``hrcsim/paper/ref2022.py``).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pandas as pd

from benchmarks.ref2022_episode import SOLVE_CLOCKS, VARIANTS, WALL_CAP_S

GRID_PF = (0.3, 0.6, 0.9)  # the paper's Tables III-IV
GRID_PE = (0.1, 0.4, 0.8)
DEFAULT_OUT = Path("hrcsim/paper/data/ref2022")


def _code_dir(code: str) -> tuple[str, str]:
    """(a folder holding the 2022 files, their commit). A bare git folder is unpacked from its HEAD."""
    p = Path(code)
    if (p / "planner.py").exists():
        commit = (p / "COMMIT").read_text().strip() if (p / "COMMIT").exists() else _git(p, "rev-parse", "HEAD")
        return str(p), commit or "unknown"
    if (p / "HEAD").exists() and (p / "objects").exists():
        tmp = tempfile.mkdtemp(prefix="ref2022_code_")
        tar = subprocess.run(["git", f"--git-dir={p}", "archive", "HEAD"], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=tar, check=True)
        return tmp, _git(p, "rev-parse", "HEAD", git_dir=True)
    raise SystemExit(f"--code {code}: neither a checkout holding planner.py nor a git folder")


def _git(p: Path, *args, git_dir=False) -> str:
    flag = f"--git-dir={p}" if git_dir else f"--work-tree={p}"
    r = subprocess.run(["git", flag, *args] if git_dir else ["git", "-C", str(p), *args],
                       capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else ""


def _cells(spec: str | None) -> list[tuple[float, float]]:
    if not spec:
        return [(pf, pe) for pf in GRID_PF for pe in GRID_PE]
    out = []
    for item in spec.split(","):
        try:
            pf, pe = (float(x) for x in item.split(":"))
        except ValueError:
            raise SystemExit(f"--cells {spec!r}: each cell is P_follow:P_error, e.g. 0.3:0.8") from None
        if not (0 <= pf <= 1 and 0 <= pe <= 1):
            raise SystemExit(f"--cells {item!r}: probabilities in [0, 1]")
        out.append((pf, pe))
    return out


def _machine() -> dict:
    return {"cores": os.cpu_count(), "load_avg": list(os.getloadavg()), "python": platform.python_version(),
            "platform": platform.platform(), "processor": platform.processor() or platform.machine()}


def _one(code, pf, pe, variant, seed, args, workdir) -> dict:
    out = workdir / f"{variant}_{pf:g}_{pe:g}_{seed}.json"
    cmd = [sys.executable, "-m", "benchmarks.ref2022_episode", "--code", code, "--p-follow", str(pf),
           "--p-error", str(pe), "--variant", variant, "--seed", str(seed), "--rfast", str(args.rfast),
           "--time-limit-scale", str(args.time_limit_scale), "--wall-cap-s", str(WALL_CAP_S),
           "--solve-clock", args.solve_clock,
           "--out", str(out)]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1],
                       timeout=WALL_CAP_S + 120)
    if r.returncode != 0 or not out.exists():
        return {"p_follow": pf, "p_error": pe, "planner": variant, "seed": seed, "status": "crash",
                "failure": f"runner exit {r.returncode}: {r.stderr.strip().splitlines()[-1:] or ''}",
                "wall_s": time.perf_counter() - t0, "solves": []}
    return json.loads(out.read_text())


SAME_OPTIONS = ("rfast", "time_limit_scale", "solve_clock")  # what the parts of one run must share


def combine(argv) -> int:
    """``combine --label NAME [--out-dir DIR] PART...``: runs of one machine and set-up (other seeds or
    variants) as one run; refuses parts of another commit or set-up and an episode twice."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks ref2022 combine")
    ap.add_argument("--label", required=True)
    ap.add_argument("--out-dir", default=str(DEFAULT_OUT))
    ap.add_argument("--keep-first", action="store_true",
                    help="an episode (planner, cell, seed) in several parts: keep the first part's")
    ap.add_argument("parts", nargs="+")
    a = ap.parse_args(argv)
    metas = [json.loads((Path(p) / "run.json").read_text()) for p in a.parts]
    for key in ("commit", *SAME_OPTIONS):
        vals = {json.dumps(m.get(key, m["options"].get(key))) for m in metas}
        if len(vals) > 1:
            raise SystemExit(f"combine: the parts differ in {key} ({', '.join(sorted(vals))})")
    eps = pd.concat([pd.read_csv(Path(p) / "episodes.csv") for p in a.parts], ignore_index=True)
    key = ["planner", "p_follow", "p_error", "seed"]
    again = eps.duplicated(key, keep="first")
    if again.any() and not a.keep_first:
        raise SystemExit(f"combine: {int(again.sum())} episodes are in more than one part "
                         "(--keep-first keeps the first part's)")
    eps = eps[~again]
    solves = pd.concat([pd.read_csv(Path(p) / "solves.csv.gz").assign(part=i) for i, p in enumerate(a.parts)],
                       ignore_index=True)
    first_part = pd.concat([pd.read_csv(Path(p) / "episodes.csv")[key].assign(part=i)
                            for i, p in enumerate(a.parts)]).drop_duplicates(key, keep="first")
    solves = solves.merge(first_part, on=[*key, "part"]).drop(columns="part")
    out = Path(a.out_dir) / a.label
    out.mkdir(parents=True, exist_ok=True)
    eps.sort_values(["planner", "p_follow", "p_error", "seed"]).to_csv(out / "episodes.csv", index=False)
    solves.to_csv(out / "solves.csv.gz", index=False)
    meta = {"code": metas[0]["code"], "commit": metas[0]["commit"], "parts": metas,
            "dropped_repeats": int(again.sum()),
            "options": {k: metas[0]["options"].get(k) for k in SAME_OPTIONS}}
    (out / "run.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(f"{len(eps)} episodes from {len(metas)} parts -> {out}")
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["combine"]:
        return combine(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", required=True)
    ap.add_argument("--runs", type=int, default=20, help="episodes (seeds) per cell and variant")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=os.cpu_count())
    ap.add_argument("--variants", default="adaptive,nonadaptive_e0,nonadaptive_e035")
    ap.add_argument("--cells", default=None, help="P_follow:P_error,... (default: the paper's 9)")
    ap.add_argument("--rfast", type=float, default=15.0)
    ap.add_argument("--time-limit-scale", type=float, default=1.0)
    ap.add_argument("--solve-clock", choices=SOLVE_CLOCKS, default="wall",
                    help="wall: the 2022 clock (solving takes rfast x its wall time); frozen: solving takes none")
    ap.add_argument("--budget-s", type=float, default=None)
    ap.add_argument("--label", required=True, help="the run's folder name, e.g. h100_2026-12-25")
    ap.add_argument("--out-dir", default=str(DEFAULT_OUT))
    args = ap.parse_args(argv)
    variants = [v for v in args.variants.split(",") if v]
    bad = [v for v in variants if v not in VARIANTS]
    if bad:
        raise SystemExit(f"--variants {','.join(bad)}: allowed {', '.join(VARIANTS)}")
    if args.jobs < 1 or args.jobs > (os.cpu_count() or 1):
        raise SystemExit(f"--jobs {args.jobs}: 1 to {os.cpu_count()} (one episode per core at most)")
    code, commit = _code_dir(args.code)
    cells = _cells(args.cells)
    # Interleaved so that a budget cut leaves every cell with about as many episodes.
    todo = [(pf, pe, v, s) for s in range(args.first_seed, args.first_seed + args.runs)
            for v in variants for pf, pe in cells]
    out = Path(args.out_dir) / args.label
    out.mkdir(parents=True, exist_ok=True)
    meta = {"code": "aslali/lead-follow-cobot-simulation", "commit": commit, "machine_before": _machine(),
            "date": time.strftime("%Y-%m-%d"),
            "options": {k: v for k, v in vars(args).items() if k not in ("code", "out_dir")},
            "solver": {"pulp": _version("pulp"), "highspy": _version("highspy"), "threads": 1}}
    t0 = time.perf_counter()
    workdir = Path(tempfile.mkdtemp(prefix="ref2022_eps_"))
    records, skipped = [], []

    def task(item):
        if args.budget_s is not None and time.perf_counter() - t0 > args.budget_s:
            skipped.append(item)
            return None
        rec = _one(code, *item, args, workdir)
        print(f"{rec['planner']:>17} ({rec['p_follow']:g}, {rec['p_error']:g}) seed {rec['seed']:>3}: "
              f"{rec['status']:<7} errors {rec.get('n_human_errors', '-')} assigned "
              f"{rec.get('n_assigned_to_human', '-')} wall {rec['wall_s']:.1f}s", flush=True)
        return rec

    with ThreadPoolExecutor(args.jobs) as pool:
        records = [r for r in pool.map(task, todo) if r is not None]
    meta["wall_s"] = time.perf_counter() - t0
    meta["machine_after"] = _machine()
    meta["not_run"] = [list(x) for x in skipped]
    solves = [{"planner": r["planner"], "p_follow": r["p_follow"], "p_error": r["p_error"], "seed": r["seed"], **s}
              for r in records for s in r.get("solves", [])]
    eps = pd.DataFrame([{k: v for k, v in r.items() if k != "solves"} for r in records])
    eps = eps.sort_values(["planner", "p_follow", "p_error", "seed"]).reset_index(drop=True)
    eps.to_csv(out / "episodes.csv", index=False)
    pd.DataFrame(solves).to_csv(out / "solves.csv.gz", index=False)
    (out / "run.json").write_text(json.dumps(meta, indent=1) + "\n")
    done = eps.status.eq("done")
    print(f"{len(eps)} episodes ({int(done.sum())} done, {int((~done).sum())} not), {len(solves)} solves, "
          f"{meta['wall_s']:.0f} s -> {out}")
    return 0


def _version(name: str) -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version(name)
    except PackageNotFoundError:
        return "missing"


if __name__ == "__main__":
    sys.exit(main())
