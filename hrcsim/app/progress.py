"""Progress of the long phases (episodes, sweep cells, replay sessions, render frames), by tqdm.

Bars go to stderr. On a terminal they redraw in place (at most every ``TTY_EVERY_S``), in the
process that owns it (``own_terminal``: the command's own, not a launcher's workers);
when stdout is not a terminal (a log file, a pipe, a batch job) a bar writes nothing for
its first minute and then one plain line per minute at most (``LOG_EVERY_S``), so short
runs stay quiet and long ones leave a trace in the log. ``quiet=true`` turns them off.

The episode bar is fed by the host loop between rounds (``hrcsim.run.simulate``'s
``progress`` callable); nothing here touches the jitted code.
"""

from __future__ import annotations

import os
import sys
import time

from tqdm import tqdm

TTY_EVERY_S = 0.2  # a terminal bar redraws at most this often (and at every step of its phase past that)
LOG_EVERY_S = 60.0  # not a terminal: at most one line this often, none during the first
COMPILE_NOTE = "compiling round functions, first run only (kept in the compile cache for later runs)"


FALLBACK_COLS, FALLBACK_ROWS = 100, 24  # the terminal's size when it does not tell it (a bare pseudo-terminal)


def _columns(stream) -> int:
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError):
        return 0


OWNER_ENV = "HRCSIM_PROGRESS_OWNER"  # the pid of the process whose bars own the terminal


def own_terminal() -> None:
    """Make this process the one that draws on the terminal, unless a parent hrcsim already is.

    The processes a launcher starts (joblib workers, local Ray or submitit jobs) inherit the
    variable, so their bars write log lines instead of redrawing over each other's."""
    os.environ.setdefault(OWNER_ENV, str(os.getpid()))


def interactive() -> bool:
    """Whether progress may redraw in place: stdout is a terminal this process owns."""
    return sys.stdout.isatty() and os.environ.get(OWNER_ENV, str(os.getpid())) == str(os.getpid())


class _Lines:
    """A stream for tqdm that writes each redraw as its own line (logs have no carriage return)."""

    def __init__(self, stream):
        self.stream = stream

    def write(self, s: str) -> None:
        text = s.replace("\r", "").rstrip()
        if text:
            self.stream.write(text + "\n")

    def flush(self) -> None:
        self.stream.flush()


class Bar:
    """One tqdm bar of a phase: ``n`` of ``total`` ``unit``s, with rate and ETA.

    ``set(done)`` moves it to an absolute count; ``tick(note)`` redraws it when nothing was
    done since the last redraw (so a terminal sees time pass); disabled when ``quiet``.
    """

    def __init__(self, total: int, desc: str, unit: str, quiet: bool = False, stream=None):
        self.tty = interactive()
        self.quiet = quiet
        stream = stream or sys.stderr
        sized = self.tty and _columns(stream) > 0
        self.nested = bool(_OPEN)  # a cell's bar under a sweep's: cleared when done
        self.bar = tqdm(
            total=total, desc=desc, unit=unit, disable=quiet, leave=not self.nested, dynamic_ncols=sized,
            ncols=None if sized else FALLBACK_COLS, nrows=None if sized else FALLBACK_ROWS,
            file=stream if self.tty else _Lines(stream), miniters=1,
            mininterval=TTY_EVERY_S if self.tty else LOG_EVERY_S,
            delay=0 if self.tty else LOG_EVERY_S, ascii=not self.tty,
        )
        self._open = not quiet
        if self._open:
            _OPEN.append(self)

    def set(self, done: int, total: int | None = None) -> None:
        if self.quiet:
            return
        if total is not None and total != self.bar.total:
            self.bar.total = total
        step = int(done) - self.bar.n
        if step > 0:
            self.bar.update(step)
        else:
            self.tick()

    def tick(self, note: str | None = None) -> None:
        """Redraw if the bar is due: ``TTY_EVERY_S`` after the last on a terminal, ``LOG_EVERY_S`` in a log."""
        if self.quiet:
            return
        if note is not None:
            self.bar.set_postfix_str(note, refresh=False)
        now = time.time()
        every = TTY_EVERY_S if self.tty else LOG_EVERY_S
        if now - self.bar.start_t >= self.bar.delay and now - self.bar.last_print_t >= every:
            self.bar.refresh()

    def write(self, text: str) -> None:
        """A message of the phase, printed above the bar; none in a log (there the bar is its own trace)."""
        if not self.quiet and self.tty:
            self.bar.write(text, file=sys.stderr)

    def close(self) -> None:
        self.bar.close()
        if self._open:
            self._open = False
            _OPEN.remove(self)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


_OPEN: list[Bar] = []  # the bars open in this process, outermost first
_ANNOUNCED = {"compile": False}


class _Phase:
    """A phase's callable that owns at most one ``Bar`` (``self.bar``), closed on leaving ``with``."""

    bar: "Bar | None" = None

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Episodes(_Phase):
    """The ``progress`` callable of ``simulate``: episodes done / N, a bar per run of rounds.

    ``simulate`` calls it with ``(done, total, elapsed)`` between rounds and once with
    ``compiling=True`` before round functions are first called at a batch shape; the compile
    phase is announced once per process.
    """

    def __init__(self, quiet: bool = False, desc: str = "episodes"):
        self.quiet, self.desc = quiet, desc
        self.bar: Bar | None = None

    def __call__(self, done: int, total: int, elapsed: float, compiling: bool = False) -> None:
        if self.quiet:
            return
        if self.bar is None or self.bar.bar.total != total or done < self.bar.bar.n:
            self.close()  # a new simulate call (population=study runs one per pattern)
            self.bar = Bar(total, self.desc, "ep", self.quiet)
        if compiling:
            if not _ANNOUNCED["compile"]:
                _ANNOUNCED["compile"] = True
                if self.bar.tty:
                    self.bar.write(f"hrcsim: {COMPILE_NOTE}")
                else:  # a log: said at once, since the bar's first line comes a minute later
                    print(f"hrcsim: {COMPILE_NOTE}", file=sys.stderr, flush=True)
            self.bar.tick("compiling")
            return
        self.bar.bar.set_postfix_str("", refresh=False)
        self.bar.set(done)


class Steps(_Phase):
    """A callable for a phase that tells its size, then ticks: ``steps(n, passes)`` opens a bar of
    ``n * passes`` steps (n ``unit``s, each done ``passes`` times), ``steps()`` marks one done."""

    def __init__(self, desc: str, unit: str, quiet: bool = False):
        self.desc, self.unit, self.quiet = desc, unit, quiet
        self.bar: Bar | None = None
        self.done = 0

    def __call__(self, n: int | None = None, passes: int = 1) -> None:
        if n is not None:
            self.close()
            desc = self.desc if passes == 1 else f"{self.desc} ({n} x {passes} passes)"
            self.bar, self.done = Bar(int(n) * int(passes), desc, self.unit, self.quiet), 0
            return
        if self.bar is not None:
            self.done += 1
            self.bar.set(self.done)
            if self.done >= self.bar.bar.total:
                self.close()  # before the phase prints its result
