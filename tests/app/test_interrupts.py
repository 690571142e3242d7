"""A signal ends a command as a signal, even where the code it lands in turns it into another error."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# ``cli.main`` with a command body that swallows a Ctrl-C and fails instead, as a library's error
# path may (argv[1] "signal"), or fails without any signal (argv[1] "none").
SWALLOWED = """
import os, signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)
from hrcsim import cli

def body(argv):
    try:
        if sys.argv[1] == "signal":
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(30)
    except KeyboardInterrupt:
        pass
    raise SystemExit(1)

cli._main = body
sys.exit(cli.main([]))
"""


@pytest.mark.parametrize("mode, code", [("signal", 130), ("none", 1)])
def test_an_interrupt_turned_into_an_error_still_exits_as_interrupted(mode, code):
    p = subprocess.run([sys.executable, "-c", SWALLOWED, mode], capture_output=True, text=True, timeout=120,
                       cwd=REPO)
    assert p.returncode == code, (p.stdout, p.stderr)
    assert ("hrcsim: interrupted" in p.stderr) == (mode == "signal"), p.stderr


# A sweep whose second cell receives a Ctrl-C that its code turns into a RuntimeError.
SWEEP = """
import os, signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)
from hrcsim import cli
from hrcsim.app import run

real = run.run_cell

def cell(cfg):
    if cfg.n_humans == 2:
        try:
            os.kill(os.getpid(), signal.SIGINT)
            import time; time.sleep(30)
        except KeyboardInterrupt:
            raise RuntimeError("a library's own error, raised while handling the interrupt")
    return real(cfg)

run.run_cell = cell
sys.exit(cli.main(["sweep", sys.argv[1], "out=" + sys.argv[2], "quiet=true", "dynamics=event",
                   "solver.processes=1"]))
"""


@pytest.mark.slow
def test_a_sweep_cell_whose_interrupt_became_an_error_is_recorded_interrupted(tmp_path):
    f = tmp_path / "two.yaml"
    f.write_text("params:\n  n_humans: [1, 2]\n")
    out = tmp_path / "sweep"
    p = subprocess.run([sys.executable, "-c", SWEEP, str(f), str(out)], capture_output=True, text=True,
                       timeout=600, cwd=REPO)
    assert p.returncode == 130, (p.stdout, p.stderr)
    rec = json.loads((out / "sweep.json").read_text())
    assert rec["status"] == "interrupted", rec
    assert rec["missing"] == ["pf0.6_pe0.1_adaptive_n_humans2"], rec
    assert "Traceback" not in p.stdout + p.stderr and "RuntimeError" not in p.stderr, p.stderr


# A library whose own handler takes the Ctrl-C and raises KeyboardInterrupt, which its error path then
# turns into another error: hrcsim's handler never runs, the interrupt is only in the exception's chain.
FOREIGN = """
import signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)
from hrcsim import cli

def body(argv):
    try:
        raise KeyboardInterrupt  # as a handler of the library's own would
    except KeyboardInterrupt:
        raise RuntimeError("the library's error")

cli._main = body
sys.exit(cli.main([]))
"""


def test_an_interrupt_only_in_the_exception_chain_still_exits_as_interrupted():
    p = subprocess.run([sys.executable, "-c", FOREIGN], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert p.returncode == 130, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr and "hrcsim: interrupted" in p.stderr, p.stderr


def test_the_chain_check_finds_an_interrupt_behind_other_errors():
    from hrcsim.app import interrupts

    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as k:
            raise ValueError("b") from k
    except ValueError as v:
        chained = v
    assert interrupts.caused_by_signal(chained)
    assert not interrupts.caused_by_signal(ValueError("alone"))
