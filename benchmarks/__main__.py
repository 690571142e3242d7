"""python -m benchmarks <name> [options]: run one benchmark; without a name, list them (benchmarks/README.md)."""

from __future__ import annotations

import importlib
import sys

BENCHMARKS = {  # name -> (module, one line)
    "run": ("benchmarks.run", "episodes/s and the wall-time split per population size, backend and variant (make bench)"),
    "memory": ("benchmarks.memory", "peak RSS of `hrcsim run` against the number of humans"),
    "xcheck": ("benchmarks.xcheck", "do two runs (files, studies or sweeps) agree cell by cell? 95% CIs and Welch z"),
    "overhead": ("benchmarks.overhead", "planning wall per solved decision over CP-SAT solve(): build / search / rest"),
    "solve_candidates": ("benchmarks.solve_candidates", "cheaper CP-SAT solves (merged models, hints) on the planner's models: ratio, changes"),
    "record": ("benchmarks.record", "record a run's planning decisions to npz (input of overhead and milp_baseline)"),
    "milp_baseline": ("benchmarks.milp_baseline", "the paper's MILPs in PuLP + CBC against CP-SAT: agreement and time"),
    "ref2022": ("benchmarks.ref2022", "the 2022 simulator itself on the paper's grid, headless (HiGHS): hrcsim's yardstick"),
}


def usage() -> str:
    w = max(map(len, BENCHMARKS))
    lines = ["usage: python -m benchmarks <name> [options]   (<name> --help for its options)", ""]
    lines += [f"  {name:<{w}}  {line}" for name, (_, line) in BENCHMARKS.items()]
    lines += ["", "GPU hosts: benchmarks/gpu_paper.sh, benchmarks/gpu_round.sh; results: benchmarks/results/"]
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help", "list"):
        print(usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in BENCHMARKS:
        print(f"unknown benchmark {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    rc = importlib.import_module(BENCHMARKS[name][0]).main(rest)
    return rc if isinstance(rc, int) else 0


if __name__ == "__main__":
    sys.exit(main())
