"""Peak resident memory of ``hrcsim run`` against the number of humans (issue 7: memory bounded).

    python -m benchmarks memory [--n 2000 10000 20000] [--tag NAME] [overrides ...]

Each N runs ``hrcsim run n_humans=N dynamics=event out=<temp> quiet=true
[overrides]`` as a child under GNU ``/usr/bin/time -v``; the peak RSS is its
"Maximum resident set size" (the largest single process of the run: the main
one; the CP-SAT worker processes are smaller). The child is the command line
``python -m hrcsim.cli`` (the ``hrcsim`` console script's module), so the
measured process is exactly what a user runs. Writes
``benchmarks/results/memory_<tag>.json`` and ``.txt``. A benchmark, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).resolve().parent / "results"


def command(n: int, out: Path, overrides: list[str]) -> list[str]:
    """The measured command line: ``hrcsim run`` of ``n`` humans, event dynamics, records to ``out``."""
    return [sys.executable, "-m", "hrcsim.cli", "run", f"n_humans={n}", "dynamics=event", f"out={out}",
            "quiet=true", *overrides]


def peak_rss(cmd: list[str]) -> tuple[int, float]:
    """(peak RSS in kB, wall s) of ``cmd`` run under GNU ``/usr/bin/time -v``; exits on failure."""
    t0 = time.time()
    p = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True, cwd=REPO)
    wall = time.time() - t0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[1:])} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    return int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr).group(1)), wall


def measure(n: int, overrides: list[str]) -> dict:
    import pyarrow.parquet as pq

    out = Path(tempfile.mkdtemp(prefix=f"hrcsim_mem_{n}_"))
    cmd = command(n, out, overrides)
    try:
        kb, wall = peak_rss(cmd)
        files = {f.name: f.stat().st_size for f in sorted(out.glob("*.parquet"))}
        rows = {f.name: pq.read_metadata(f).num_rows for f in sorted(out.glob("*.parquet"))}
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return {"n_humans": n, "peak_rss_kb": kb, "peak_rss_mb": round(kb / 1024, 1), "wall_s": round(wall, 1),
            "file_bytes": files, "rows": rows, "command": " ".join(cmd[1:])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks memory", description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[2000, 10000])
    ap.add_argument("--tag", default="event")
    ap.add_argument("--out-dir", type=Path, default=RESULTS, help="where memory_<tag>.json and .txt go")
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args(argv)
    a.out_dir.mkdir(parents=True, exist_ok=True)
    rec = {"machine": f"{platform.node()} {os.cpu_count()} cores", "python": platform.python_version(),
           "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "overrides": a.overrides, "runs": []}
    lines = []
    for n in a.n:
        r = measure(n, a.overrides)
        rec["runs"].append(r)
        line = f"N={n:>7d}  peak RSS {r['peak_rss_mb']:8.1f} MB  wall {r['wall_s']:7.1f} s  rows {r['rows']}"
        print(line, flush=True)
        lines.append(line)
        (a.out_dir / f"memory_{a.tag}.json").write_text(json.dumps(rec, indent=1) + "\n")
        (a.out_dir / f"memory_{a.tag}.txt").write_text(
            f"hrcsim run dynamics=event, peak RSS (/usr/bin/time -v), {rec['machine']}, {rec['started']}\n"
            + "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
