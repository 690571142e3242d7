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
config without a run folder. Exit codes: 0 done; 2 a user's mistake
(``hrcsim.errors.UserError``: a bad key, a value out of range, a missing file, a degraded run;
Hydra's own parse and config errors too), printed as one message; 1 an internal error (an
uncaught exception, with its traceback; a sweep with cells missing); 130 interrupted. This
module is the only place that turns errors into exit codes.
"""

from __future__ import annotations

import sys

from hrcsim import config, trust
from hrcsim.errors import UserError
from hrcsim.paper.sweep import register_resolver

# A launcher's worker process imports this module to run a cell's task, and names the cell's
# folder (hydra.sweep.subdir) with this resolver before the task starts.
register_resolver()

USAGE = __doc__.split("\n\n")[1]
EXIT_USER_ERROR = 2  # a user's mistake: any config error (Hydra's included), a bad path, a degraded run
EXIT_INTERNAL = 1  # an error of hrcsim itself (Python's and Hydra's code for an uncaught exception)
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C
EXIT_TERMINATED = 143  # 128 + SIGTERM
EXIT_INCOMPLETE = EXIT_INTERNAL  # a sweep that ended with cells missing (a cell failed)

SWEEP_USAGE = """usage: hrcsim sweep FILE [out=DIR] [--dry-run] [--trust] [hydra overrides]

  FILE        a sweep file, e.g. sweeps/paper_tables.yaml
  out=DIR     the sweep folder (default results/sweeps/<file>_n<N>); re-run to resume
  --dry-run   list the cells, which are done, and the Hydra multiruns; run nothing
  --trust     let the file and the command line set Hydra callbacks, launchers' code,
              search paths, output folders and interpolations (refused otherwise)
  overrides   key=value for every cell (key=a,b sweeps); hydra/launcher=local for
              local joblib processes (hydra.launcher.n_jobs=K)
"""

REPORT_USAGE = """usage: hrcsim report DIR [out=OUT] [--no-figures]

  DIR           a sweep folder (hrcsim sweep ... out=DIR, hydra.sweep.dir of hrcsim run -m,
                or the out= folder of hrcsim study)
  out=OUT       where to write (default: DIR; --out OUT is the same)
  --no-figures  tables and findings only
"""

REPLAY_USAGE = """usage: hrcsim replay data=PATH out=PATH [effects=true|false] [rules.NAME=VALUE ...]
                     [overwrite=true | --force] [quiet=true]

  data=PATH          a study folder (e.g. ../shared/study/dev)
  out=PATH           where the report is written (report.md, tables, figures)
  effects=false      skip the table of every rule variant (one replay instead of 20)
  rules.NAME=VALUE   a reconstruction rule of hrcsim.userstudy.replay.ReplayRules (docs/replay.md)
  overwrite=true     replace an out= folder holding another replay's report (--force)
  quiet=true         no progress bar
"""

OFFLINE_USAGE = """usage: hrcsim offline [key=value ...] [group=option ...]

Prints, as JSON, the makespan-optimal allocation of the configured scenario for a human of
speed human.speed. It takes the keys of hrcsim run (hrcsim run --help lists them).
"""

HELP = ("-h", "--help", "help")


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
    """``fn(*args)``, with a user's mistake turned into its message and exit code 2, and an error raised
    after a signal arrived turned back into that signal (``hrcsim.app.interrupts``)."""
    from hrcsim.app import interrupts

    try:
        return fn(*args)
    except UserError as exc:
        _fail(str(exc))
    except Exception as exc:
        if interrupts.caused_by_signal(exc):
            raise KeyboardInterrupt() from None  # the error a signal caused: the signal, without a traceback
        raise


def _quiet_libraries() -> None:
    """Libraries' import-time prints and INFO logs (Warp missing, OpenGL_accelerate missing, JAX's
    backend probing) become debug log records (``hrcsim.app.noise``).

    Called before the app modules are imported, since importing them starts JAX."""
    from hrcsim.app import noise

    noise.quiet()


def _refused_first() -> None:
    """A folder the output callback refused is said before the task imports JAX (seconds later)."""
    from hrcsim.app import output

    _guarded(output.raise_if_refused)


# Hydra tasks: module-level functions, so that a launcher can pickle them.
def task_run(cfg) -> None:
    _refused_first()
    _quiet_libraries()
    from hrcsim.app import run

    _guarded(run.run_cell, cfg)


def task_study(cfg) -> None:
    _refused_first()
    _quiet_libraries()
    from hrcsim.app import study

    _guarded(study.run_study, cfg)


def task_render(cfg) -> None:
    _refused_first()
    _quiet_libraries()
    from hrcsim.app import render

    _guarded(render.run_render, cfg)


def cmd_offline(args: list[str]) -> int:
    if any(a in HELP for a in args):
        print(OFFLINE_USAGE)
        return 0
    if not TRUSTED["on"]:
        _guarded(trust.refuse_untrusted, args, "hrcsim offline: the command line")
    _quiet_libraries()
    from hrcsim.app import offline

    print(_guarded(offline.run_offline, args))
    return 0


def cmd_replay(args: list[str]) -> int:
    if any(a in HELP for a in args):
        print(REPLAY_USAGE)
        return 0
    if not args:
        _fail(f"replay: data=PATH and out=PATH are needed\n{REPLAY_USAGE}")
    _quiet_libraries()
    from hrcsim.app import replay

    _guarded(replay.run_replay, args)
    return 0


def cmd_sweep(args: list[str]) -> int:
    if any(a in HELP for a in args):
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
    if not TRUSTED["on"]:
        _guarded(trust.refuse_untrusted, overrides, "hrcsim sweep: the command line")
    from hrcsim.app import sweep

    status = _guarded(sweep.run_sweep, file, overrides, out, dry, task_run, ["hrcsim", "sweep", file, *rest],
                      TRUSTED["on"])
    return 0 if status in ("finished", "dry-run") else EXIT_INCOMPLETE


def cmd_report(args: list[str]) -> int:
    if any(a in HELP for a in args):
        print(REPORT_USAGE)
        return 0
    out, figures, rest = None, True, []
    it = iter(args)
    for a in it:
        if a == "--out":
            out = next(it, None)
            if out is None:
                _fail("report: --out needs a folder")
        elif a.startswith(("--out=", "out=")):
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


class PipeSafe:
    """A standard stream whose reader may go away (``hrcsim run ... | head -1``): once a write finds the pipe
    closed, the stream is pointed at /dev/null and the command runs on to its manifest, silently."""

    def __init__(self, stream):
        self._stream = stream

    def _closed(self) -> None:
        import os

        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())
        except (OSError, ValueError):
            pass

    def write(self, text):
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._closed()
            return len(text)

    def flush(self):
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._closed()

    def __getattr__(self, name):
        return getattr(self._stream, name)


def main(argv: list[str] | None = None) -> int:
    from hrcsim.app import interrupts

    interrupts.install()
    sys.stdout = PipeSafe(sys.stdout)
    try:
        code = _main(argv)
    except BaseException as exc:
        # An interrupt, or an error (Hydra's exit 1 included) that a signal caused: the signal's exit.
        succeeded = isinstance(exc, SystemExit) and exc.code in (0, None)
        if not succeeded and interrupts.caused_by_signal(exc):
            return _stopped()
        raise
    return _stopped() if interrupts.received() and code != 0 else code


def _stopped() -> int:
    """The message and exit code of a command stopped by a signal (a Ctrl-C unless SIGTERM was received)."""
    from hrcsim.app import interrupts

    what = interrupts.received() or interrupts.SIGINT_NAME
    # Every table goes to a temp file renamed only when complete, and a cell's manifest
    # is written last: what an interrupt leaves is either finished or recomputed next time.
    print(f"hrcsim: {what}; no partial result file was written (a cell without a verified "
          "manifest.json is recomputed when the command is run again)", file=sys.stderr, flush=True)
    return EXIT_TERMINATED if what == interrupts.SIGTERM_NAME else EXIT_INTERRUPTED


def _main(argv: list[str] | None = None) -> int:
    from hrcsim.app import progress

    progress.own_terminal()  # a launcher's worker processes log their progress instead of drawing it
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in HELP:
        from hrcsim.app.configs import EXIT_CODES

        print("usage: hrcsim <command> [hydra overrides]\n\n" + USAGE
              + "\n\n`hrcsim <command> --help` tells each command's arguments.\n\n" + EXIT_CODES)
        return 0
    sub, rest = argv[0], argv[1:]
    rest = _force(sub, rest)
    TRUSTED["on"] = trust.TRUST_FLAG in rest
    rest = [a for a in rest if a != trust.TRUST_FLAG]
    config.register()
    if sub in COMMANDS:
        return COMMANDS[sub](rest)
    if sub not in HYDRA_APPS:
        _fail(f"unknown command {sub!r}; commands: {', '.join(COMMANDS)}, {', '.join(HYDRA_APPS)}")
    return hydra_command(sub, rest)


# Hydra's options after which hrcsim checks nothing itself: Hydra's own help and tools (the options
# that read configs from elsewhere are refused first: ``hrcsim.trust``).
HYDRA_OWN = ("hydra_help", "shell_completion")
TRUSTED = {"on": False}  # --trust given: overrides may run code or write outside out= (hrcsim.trust)


def hydra_command(sub: str, rest: list[str]) -> int:
    """``run``, ``study``, ``render``: the config checked here (every cell of a multirun), then Hydra.

    The check composes and validates before JAX or any app module is imported and before Hydra
    makes its run folder, so a mistake costs a second, exits 2 and leaves nothing behind.
    """
    from hydra._internal.utils import get_args_parser

    from hrcsim.app import configs, output

    parser = get_args_parser()
    parser.prog = f"hrcsim {sub}"
    _guarded(trust.refuse_options, rest, sub)
    args = parser.parse_intermixed_args(rest)  # a malformed option: argparse's message, exit 2
    if args.help:
        print(configs.help_text(sub))
        return 0
    if not TRUSTED["on"]:
        _guarded(trust.refuse_untrusted, args.overrides, f"hrcsim {sub}: the command line")
    if not any(getattr(args, k) for k in HYDRA_OWN) and "--version" not in rest:
        _guarded(configs.precheck, args.overrides, args.multirun)
    options = [a for a in rest if a not in args.overrides]
    sys.argv = [f"hrcsim {sub}"] + options + args.overrides
    try:
        configs.hydra_app(HYDRA_APPS[sub])()
    except SystemExit as exc:
        if exc.code == EXIT_INTERNAL and not output.hydra_launched():
            # Hydra printed why it refused its own arguments (--config-name, --config-dir, ...)
            # before composing a config: a user's mistake.
            return EXIT_USER_ERROR
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
