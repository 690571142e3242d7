"""Progress as a user sees it: a real ``hrcsim run`` on a pseudo-terminal, and in a pipe."""

from __future__ import annotations

import pytest

import os
import re
import select
import subprocess
import sys

RUN = ["run", "n_humans=50", "dynamics=event", "solver.processes=1"]
BAR = re.compile(r"episodes:\s+\d+%.*?(\d+)/50 \[")


def _read(master: int, p: subprocess.Popen, timeout_s: float = 600) -> str:
    """Everything ``p`` writes on the pseudo-terminal ``master`` until it exits."""
    chunks = []
    try:
        while True:
            ready, _, _ = select.select([master], [], [], 1.0)
            if ready:
                try:
                    data = os.read(master, 65536)
                except OSError:  # the child closed the terminal (Linux raises EIO)
                    break
                if not data:
                    break
                chunks.append(data)
            elif p.poll() is not None:
                break
        p.wait(timeout=timeout_s)
    finally:
        os.close(master)
    return b"".join(chunks).decode(errors="replace")


def on_pty(args: list[str]) -> tuple[int, str]:
    """Run ``hrcsim args`` with stdin, stdout and stderr on a new pseudo-terminal; (exit code, what it drew)."""
    master, slave = os.openpty()
    env = {k: v for k, v in os.environ.items() if k != "HRCSIM_PROGRESS_OWNER"}  # the command owns its terminal
    p = subprocess.Popen([sys.executable, "-m", "hrcsim.cli", *args], stdin=slave, stdout=slave, stderr=slave,
                         close_fds=True, env=env)
    os.close(slave)
    text = _read(master, p)
    return p.returncode, text


@pytest.mark.slow
def test_run_on_a_terminal_draws_progress(tmp_path):
    rc, text = on_pty([*RUN, f"out={tmp_path / 'cell'}"])
    assert rc == 0, text
    draws = [m.group(0) for m in (BAR.search(s) for s in text.split("\r")) if m]
    assert len(set(draws)) >= 3, text  # the bar is redrawn as the rounds go, not only at the end
    counts = [int(BAR.search(d).group(1)) for d in draws]
    assert counts == sorted(counts) and counts[-1] == 50
    assert "ep/s" in text  # a rate
    assert text.count("compiling round functions") <= 1


@pytest.mark.slow
def test_run_in_a_pipe_is_quiet(tmp_path):
    p = subprocess.run([sys.executable, "-m", "hrcsim.cli", *RUN, f"out={tmp_path / 'cell'}"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "\r" not in p.stderr and not BAR.search(p.stderr), p.stderr  # short run, not a terminal: no bar
    # the compile notice, once, on stderr: the one line a log gets before the bar's first minute
    assert p.stderr.count("compiling round functions") == 1 and "compiling" not in p.stdout
    assert "makespan" in p.stdout  # the summary itself is there


@pytest.mark.slow
def test_a_launcher_worker_on_the_terminal_logs_instead_of_drawing(tmp_path):
    """A process started by another hrcsim (a joblib worker, a local Ray job) does not redraw its bars."""
    master, slave = os.openpty()
    env = dict(os.environ, HRCSIM_PROGRESS_OWNER="1")  # the terminal is another process's
    p = subprocess.Popen([sys.executable, "-m", "hrcsim.cli", *RUN, f"out={tmp_path / 'cell'}"], stdin=slave,
                         stdout=slave, stderr=slave, close_fds=True, env=env)
    os.close(slave)
    text = _read(master, p)
    assert p.returncode == 0, text
    assert not BAR.search(text) and "makespan" in text


@pytest.mark.slow
def test_quiet_on_a_terminal_draws_nothing(tmp_path):
    rc, text = on_pty(["run", "n_humans=4", "dynamics=event", "solver.processes=1", "quiet=true",
                       f"out={tmp_path / 'cell'}"])
    assert rc == 0, text
    assert "ep/s" not in text and "episodes:" not in text and "makespan" in text
