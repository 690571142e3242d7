"""The ``hrcsim`` command: how each subcommand is typed; what it does is ``hrcsim.app``'s.

    hrcsim run [overrides]       one scenario cell, N humans, summary + Parquet
    hrcsim study [overrides]     the 9 human cells x 3 planners, printed tables
    hrcsim offline [overrides]   makespan-optimal allocation, as JSON
    hrcsim replay data=PATH out=PATH   real study sessions through the estimator
    hrcsim sweep FILE [overrides]      the cells of a sweep file (sweeps/*.yaml), resumable
    hrcsim report DIR                  tables, findings and figures of a sweep folder
    hrcsim render [overrides]    one episode: Gantt chart, beliefs, room pictures (frames/*.png, room.gif)
    hrcsim merge out=DIR SHARD_DIR...  the shards of one cell (hrcsim run shard=i/k) as the whole cell's folder

``run``, ``study`` and ``render`` are Hydra applications (``-m``, ``--cfg`` work as usual;
``--help`` lists every key from the schema); their config, and that of every cell of a
multirun, is composed and checked here before Hydra starts. ``offline`` composes the same
config without a run folder. A user's mistake (``hrcsim.errors.UserError``: a bad key, a
value out of range, a missing file) prints one message and exits 2; this module is the only
place that does so.
"""

from __future__ import annotations

import logging
import sys

from hrcsim import config
from hrcsim.errors import UserError
from hrcsim.paper import sweep as _sweep_cells  # noqa: F401  registers the cell-name resolver that sweep jobs use

USAGE = __doc__.split("\n\n")[1]
EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C
EXIT_INCOMPLETE = 1  # a sweep that ended with cells missing

SWEEP_USAGE = """usage: hrcsim sweep FILE [out=DIR] [--dry-run] [hydra overrides]

  FILE        a sweep file, e.g. sweeps/paper_tables.yaml
  out=DIR     the sweep folder (default results/sweeps/<file>_n<N>); re-run to resume
  --dry-run   list the cells, which are done, and the Hydra multiruns; run nothing
  overrides   key=value for every cell (key=a,b sweeps); hydra/launcher=local for
              local joblib processes (hydra.launcher.n_jobs=K)
"""

REPORT_USAGE = """usage: hrcsim report DIR [--out OUT] [--no-figures]

  DIR     a sweep folder (hrcsim sweep ... out=DIR, or hydra.sweep.dir of hrcsim run -m)
  --out   where to write (default: DIR)
"""


MERGE_USAGE = """usage: hrcsim merge out=DIR SHARD_DIR... [--force]

  out=DIR     the folder of the whole cell (what hrcsim run without shard= writes)
  SHARD_DIR   the out= folders of hrcsim run ... shard=0/k, ..., shard=k-1/k (all k, any order)
  --force     replace DIR if it holds the results of another config (overwrite=true)
"""

FORCE_COMMANDS = ("run", "study", "render", "sweep", "replay", "merge")  # the commands that write an out= folder


def _force(sub: str, args: list[str]) -> list[str]:
    """``--force`` is ``overwrite=true``: replace an out= folder holding another config's results."""
    if sub not in FORCE_COMMANDS or "--force" not in args:
        return args
    return [a for a in args if a != "--force"] + ["overwrite=true"]


def _fail(msg: str):
    print(f"hrcsim: {msg}", file=sys.stderr)
    sys.exit(EXIT_USER_ERROR)


def _guarded(fn, *args):
    """``fn(*args)``, with a user's mistake turned into its message and exit code 2."""
    try:
        return fn(*args)
    except UserError as exc:
        _fail(str(exc))


def _quiet_libraries() -> None:
    """JAX logs its backend probing (no TPU, ...) at INFO when first used: not the user's business.

    Called before the app modules are imported, since importing them starts JAX."""
    logging.getLogger("jax").setLevel(logging.WARNING)


# Hydra tasks: module-level functions, so that a launcher can pickle them.
def task_run(cfg) -> None:
    _quiet_libraries()
    from hrcsim.app import run

    _guarded(run.run_cell, cfg)


def task_study(cfg) -> None:
    _quiet_libraries()
    from hrcsim.app import study

    _guarded(study.run_study, cfg)


def task_render(cfg) -> None:
    _quiet_libraries()
    from hrcsim.app import render

    _guarded(render.run_render, cfg)


def cmd_offline(args: list[str]) -> int:
    _quiet_libraries()
    from hrcsim.app import offline

    print(_guarded(offline.run_offline, args))
    return 0


def cmd_replay(args: list[str]) -> int:
    _quiet_libraries()
    from hrcsim.app import replay

    _guarded(replay.run_replay, args)
    return 0


def cmd_sweep(args: list[str]) -> int:
    if args and args[0] in ("-h", "--help", "help"):
        print(SWEEP_USAGE)
        return 0
    dry = "--dry-run" in args
    args = [a for a in args if a not in ("--dry-run", "-m", "--multirun")]
    if not args:
        _fail(f"sweep: a sweep file is needed\n{SWEEP_USAGE}")
    file, rest = args[0], args[1:]
    if file.startswith("-") or "=" in file:
        _fail(f"sweep: the first argument must be a sweep file, not {file!r}\n{SWEEP_USAGE}")
    out = None
    overrides = []
    for o in rest:
        if o.startswith("-"):
            _fail(f"sweep: unknown option {o!r}\n{SWEEP_USAGE}")
        k = o.split("=", 1)[0].lstrip("+")
        if k in ("out", "hydra.sweep.dir"):
            out = o.split("=", 1)[1] if "=" in o else ""
        elif k == "hydra.sweep.subdir":
            _fail("sweep: the cell folders are named by hrcsim sweep; hydra.sweep.subdir cannot be set")
        else:
            overrides.append(o)
    from hrcsim.app import sweep

    status = _guarded(sweep.run_sweep, file, overrides, out, dry, task_run, ["hrcsim", "sweep", file, *rest])
    return 0 if status in ("finished", "dry-run") else EXIT_INCOMPLETE


def cmd_report(args: list[str]) -> int:
    if args and args[0] in ("-h", "--help", "help"):
        print(REPORT_USAGE)
        return 0
    out, figures, rest = None, True, []
    it = iter(args)
    for a in it:
        if a == "--out":
            out = next(it, None)
            if out is None:
                _fail("report: --out needs a folder")
        elif a.startswith("--out="):
            out = a.split("=", 1)[1]
        elif a == "--no-figures":
            figures = False
        elif a.startswith("-"):
            _fail(f"report: unknown option {a!r}\n{REPORT_USAGE}")
        else:
            rest.append(a)
    if len(rest) != 1:
        _fail(f"report: one sweep folder expected\n{REPORT_USAGE}")
    from hrcsim.app import report

    _guarded(report.run_report, rest[0], out, figures)
    return 0


def cmd_merge(args: list[str]) -> int:
    if not args or args[0] in ("-h", "--help", "help"):
        print(MERGE_USAGE, file=sys.stdout if args else sys.stderr)
        return 0 if args else EXIT_USER_ERROR
    out, overwrite, folders = None, False, []
    for a in args:
        if a.startswith("out="):
            out = a.split("=", 1)[1]
        elif a in ("overwrite=true", "overwrite=True"):
            overwrite = True
        elif a.startswith("-") or "=" in a:
            _fail(f"merge: unknown argument {a!r}\n{MERGE_USAGE}")
        else:
            folders.append(a)
    if not out:
        _fail(f"merge: out=DIR is needed (the folder of the whole cell)\n{MERGE_USAGE}")
    if not folders:
        _fail(f"merge: the shard folders are needed\n{MERGE_USAGE}")
    from hrcsim.app import merge

    _guarded(merge.run_merge, out, folders, overwrite)
    return 0


COMMANDS = {"offline": cmd_offline, "replay": cmd_replay, "sweep": cmd_sweep, "report": cmd_report,
            "merge": cmd_merge}
HYDRA_APPS = {"run": task_run, "study": task_study, "render": task_render}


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
    rest = _force(sub, rest)
    config.register()
    if sub in COMMANDS:
        return COMMANDS[sub](rest)
    if sub not in HYDRA_APPS:
        _fail(f"unknown command {sub!r}; commands: {', '.join(COMMANDS)}, {', '.join(HYDRA_APPS)}")
    return hydra_command(sub, rest)


# Hydra's options after which hrcsim checks nothing itself: Hydra's own help and tools, or
# another config folder than the one hrcsim checks against.
HYDRA_OWN = ("hydra_help", "shell_completion", "experimental_rerun", "config_path", "config_name", "config_dir")


def hydra_command(sub: str, rest: list[str]) -> int:
    """``run``, ``study``, ``render``: the config checked here (every cell of a multirun), then Hydra.

    The check composes and validates before JAX or any app module is imported and before Hydra
    makes its run folder, so a mistake costs a second, exits 2 and leaves nothing behind.
    """
    from hydra._internal.utils import get_args_parser

    from hrcsim.app import configs

    args = get_args_parser().parse_intermixed_args(rest)  # a malformed option: argparse's message, exit 2
    if args.help:
        print(configs.help_text(sub))
        return 0
    if not any(getattr(args, k) for k in HYDRA_OWN) and "--version" not in rest:
        _guarded(configs.precheck, args.overrides, args.multirun)
    options = [a for a in rest if a not in args.overrides]
    sys.argv = [f"hrcsim {sub}"] + options + args.overrides
    configs.hydra_app(HYDRA_APPS[sub])()
    return 0


if __name__ == "__main__":
    sys.exit(main())
