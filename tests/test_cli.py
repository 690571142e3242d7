"""The ``hrcsim`` command as a user runs it: a real process, real Hydra, real Parquet."""

from __future__ import annotations

import subprocess
import sys

import pandas as pd
import pytest

REQUIRED = [
    "p_follow", "p_error", "planner", "seed", "status", "makespan",
    "n_human_errors", "n_assigned_to_human", "n_assigned_to_robot",
]


def hrcsim(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "hrcsim.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


@pytest.mark.slow
def test_run_writes_parquet_and_prints_summary(tmp_path):
    out = tmp_path / "cell"
    p = hrcsim("run", "human.p_follow=0.3", "human.p_error=0.4", "planner=adaptive", "n_humans=3", "seed=0",
               f"out={out}", "quiet=true", "solver.processes=1", "dynamics=event")
    assert p.returncode == 0, p.stderr
    assert "n_human_errors" in p.stdout and "status: done=3" in p.stdout
    df = pd.read_parquet(out / "episodes.parquet")
    assert set(REQUIRED) <= set(df.columns)
    assert len(df) == 3 and (df.p_follow == 0.3).all() and (df.planner == "adaptive").all()
    tr = pd.read_parquet(out / "trajectories.parquet")
    assert set(tr.row) == {0, 1, 2}
    # the same command again: skipped, with the cell's numbers
    first = p.stdout
    p = hrcsim("run", "human.p_follow=0.3", "human.p_error=0.4", "planner=adaptive", "n_humans=3", "seed=0",
               f"out={out}", "quiet=true", "solver.processes=1", "dynamics=event")
    assert p.returncode == 0 and "skipped; its numbers (run " in p.stdout, p.stderr
    row = next(line for line in first.splitlines() if line.strip().startswith("n_human_errors"))
    assert row in p.stdout


def test_help_lists_config_groups():
    p = hrcsim("run", "--help")
    assert p.returncode == 0
    for group in ("scenario", "human", "planner", "dynamics", "solver"):
        assert f"{group}:" in p.stdout
    assert "nonadaptive_e035" in p.stdout
    # every key with its type, default, range and meaning, from the schema; no Hydra boilerplate
    assert "human.p_error: float = 0.1" in p.stdout and "a probability in [0, 1]" in p.stdout
    assert "_schema" not in p.stdout and "Powered by Hydra" not in p.stdout


@pytest.mark.parametrize(
    "override, words",
    [
        ("human.p_folow=0.3", ["p_folow"]),
        ("human.p_error=1.4", ["human.p_error=1.4", "[0, 1]"]),
        ("scenario.pattern=Q", ["scenario.pattern='Q'", "'B'"]),
        ("n_humans=0", ["n_humans=0", ">= 1"]),
        ("planner=greedy", ["greedy"]),
        ("devices=two", ["devices='two'", "'all'"]),
        ("devices=3", ["devices='3'", "1 to 1"]),  # more devices than JAX sees (one CPU here)
    ],
)
@pytest.mark.slow
def test_bad_input_fails_before_work_with_a_message(override, words, tmp_path):
    p = hrcsim("run", override, f"out={tmp_path}")
    assert p.returncode != 0
    msg = p.stdout + p.stderr
    assert "Traceback" not in msg
    for w in words:
        assert w in msg
    assert not (tmp_path / "episodes.parquet").exists()


def test_offline_prints_json():
    import json

    p = hrcsim("offline", "scenario.pattern=C", "human.speed=1.2")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout.strip().splitlines()[-1])
    assert d["pattern"] == "C" and d["speed"] == 1.2
    assert d["robot"]["pink"] == 4 and sum(d["robot"].values()) == 4
    assert sum(d["human"].values()) == 16


def test_unknown_command():
    p = hrcsim("fly")
    assert p.returncode == 2 and "unknown command" in p.stderr


@pytest.mark.slow
def test_render_writes_gantt_and_beliefs(tmp_path):
    p = hrcsim("render", "human.p_follow=0.3", "human.p_error=0.4", "episode_index=2", f"out={tmp_path}",
               "solver.processes=1", "render.frames=false", "render.gif=false")  # pictures: test_render.py
    assert p.returncode == 0, p.stderr
    for name in ("gantt.png", "beliefs.png", "actions.csv"):
        assert (tmp_path / name).stat().st_size > 0
    acts = pd.read_csv(tmp_path / "actions.csv")
    assert {"H1", "R1"} <= set(acts.action)


@pytest.mark.slow
def test_render_with_more_devices_than_jax_sees_fails_with_a_message(tmp_path):
    p = hrcsim("render", "devices=3", "dynamics=event", f"out={tmp_path}", "render.frames=false", "render.gif=false")
    msg = p.stdout + p.stderr
    assert p.returncode == 2 and "Traceback" not in msg
    assert "devices='3'" in msg and "1 to 1" in msg
    assert not (tmp_path / "gantt.png").exists()


# Issue 14: inputs that used to run with exit 0 and wrong or mislabelled results, or failed with a
# traceback after start, or ran a cell before refusing the next. Each is now refused at once.
FAST = ["dynamics=event", "n_humans=2", "solver.processes=1", "quiet=true"]  # quick if not refused


@pytest.mark.parametrize(
    "args, words",
    [
        (["run", "estimator.sn_shape=nan", *FAST], ["estimator.sn_shape=nan", "finite"]),
        (["run", "solver.deterministic_limit=-1", *FAST], ["solver.deterministic_limit=-1", "> 0"]),
        (["run", "population.kind=foo", *FAST], ["population.kind='foo'", "'cell', 'study'"]),
        (["run", "planner=adaptive", "planner.adaptive=false", *FAST], ["planner.adaptive=False", "planner=nonadaptive_e0"]),
        (["study", "study.p_follow=[1.5]", "study.p_error=[0.1]", "study.planners=[adaptive]", *FAST],
         ["study.p_follow[0]=1.5", "[0, 1]"]),
        (["study", "study.p_follow=[]", *FAST], ["study.p_follow=[]", "non-empty"]),
        (["run", "n_humans=1000000000000", "dynamics=event", "solver.processes=1"], ["n_humans=1000000000000", "<= 1000000"]),
        (["run", "n_humans=99999999999999999999", "dynamics=event"], ["n_humans=99999999999999999999"]),
        (["run", "seed=99999999999999999999", *FAST], ["seed=99999999999999999999", "<= 4294967295"]),
        (["run", "episode.log_actions=-1", *FAST], ["episode.log_actions=-1", ">= 1"]),
        (["run", "scenario.human_table.green=HT9", *FAST], ["scenario.human_table.green='HT9'", "'HT1', 'HT2'"]),
        (["run", "-m", "human.p_error=0.1,1.4", *FAST], ["human.p_error=1.4", "[0, 1]", "(cell: human.p_error=1.4)"]),
        (["run", "human.p_folow=0.3"], ["human.p_folow: unknown key", "closest valid keys: human.p_follow"]),
        (["run", "+human.p_folow=0.3", *FAST], ["human.p_folow: unknown key", "human.p_follow"]),
        (["run", "planner=foo"], ["planner=foo", "adaptive, nonadaptive_e0, nonadaptive_e035"]),
        (["run", "quiet=maybe"], ["quiet=maybe", "true or false"]),
        (["sweep", "EMPTY", *FAST], ["sweeps nothing", "params"]),
    ],
    ids=lambda x: " ".join(x)[:60] if isinstance(x, list) else None,
)
@pytest.mark.slow
def test_issue14_refused_at_once_with_exit_2(args, words, tmp_path):
    cwd, out = tmp_path / "cwd", tmp_path / "out"
    cwd.mkdir()
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    args = [str(empty) if a == "EMPTY" else a for a in args]
    p = hrcsim(*args, f"out={out}", cwd=cwd)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    for w in words:
        assert w in p.stderr
    assert "+human" not in p.stderr and "_schema" not in p.stderr  # no Hydra advice, no internal options
    assert not out.exists() and not any(cwd.iterdir())  # nothing ran, nothing was written


@pytest.mark.slow
def test_multirun_runs_every_checked_cell(tmp_path):
    p = hrcsim("run", "-m", "human.p_error=0.1,0.4", "n_humans=1", "dynamics=event", "solver.processes=1",
               "quiet=true", f"out={tmp_path / 'mr'}", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert len(list((tmp_path / "mr").glob("*/episodes.parquet"))) == 2


# --- issue 15: help, usage and one exit-code convention --------------------------------------


def _leaf_keys(d: dict, head: str = ""):
    for k, v in d.items():
        if isinstance(v, dict) and v:
            yield from _leaf_keys(v, f"{head}{k}.")
        else:
            yield f"{head}{k}"


@pytest.mark.parametrize("groups", [[], ["scenario=sim2022", "dynamics=event"], ["population=study", "planner=nonadaptive_e035"]])
def test_help_lists_every_leaf_key_of_the_composed_config(groups):
    from omegaconf import OmegaConf

    from hrcsim.app import configs

    keys = list(_leaf_keys(OmegaConf.to_container(configs.compose(groups), resolve=False)))
    assert len(keys) > 100
    p = hrcsim("run", "--help")
    assert p.returncode == 0
    listed = {line.split(":", 1)[0].strip() for line in p.stdout.splitlines() if line.startswith("  ") and ": " in line}
    assert [k for k in keys if k not in listed] == []
    for g, opts in configs.group_options().items():
        assert f"  {g}: {', '.join(opts)}" in p.stdout
    assert "hydra" not in listed and "Powered by Hydra" not in p.stdout and "_schema" not in p.stdout
    assert "Exit codes: 0 done; 2 a user error" in p.stdout


@pytest.mark.parametrize("command, words", [("replay", ["data=PATH", "out=PATH", "effects="]),
                                            ("offline", ["hrcsim offline", "human.speed"]),
                                            ("sweep", ["hrcsim sweep FILE", "--dry-run"]),
                                            ("report", ["hrcsim report DIR", "--no-figures"])])
def test_help_of_every_command_is_its_usage_with_exit_0(command, words):
    p = hrcsim(command, "--help")
    assert p.returncode == 0, p.stderr
    for w in ["usage: ", *words]:
        assert w in p.stdout


@pytest.mark.parametrize("command, word", [("sweep", "usage: hrcsim sweep FILE"), ("report", "usage: hrcsim report DIR"),
                                           ("replay", "usage: hrcsim replay data=PATH")])
def test_a_command_without_its_arguments_prints_usage_and_exits_2(command, word):
    p = hrcsim(command)
    assert p.returncode == 2 and word in p.stderr and "Traceback" not in p.stderr


@pytest.mark.parametrize("args", [["run", "human.p_error==0.3"], ["run", "-m", "human.p_error=range(0,1"],
                                  ["study", "'scenario.pattern=B"], ["offline", "human.speed=[1,"],
                                  ["run", "--config-name=nope"], ["run", "--config-dir=/nonexistent/conf"],
                                  ["run", "--no-such-option"]])
@pytest.mark.slow
def test_hydra_override_and_option_errors_exit_2(args, tmp_path):
    p = hrcsim(*args, cwd=tmp_path)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    assert not any(tmp_path.iterdir())  # nothing ran


def test_an_internal_error_exits_1_and_a_user_error_2(tmp_path, monkeypatch):
    """A fault injected in the run (a bug) exits 1 through Hydra; a UserError raised there exits 2."""
    import os

    from hrcsim import cli
    from hrcsim.app import progress
    from hrcsim.app import run as app_run
    from hrcsim.errors import UserError

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(progress.OWNER_ENV, str(os.getpid()))  # removed again after the test

    def bug(cfg):
        raise RuntimeError("injected fault")

    def mistake(cfg):
        raise UserError("injected user error")

    for fault, code in ((bug, 1), (mistake, 2)):
        monkeypatch.setattr(app_run, "run_cell", fault)
        with pytest.raises(SystemExit) as exc:
            cli.main(["run", "n_humans=1", "dynamics=event", f"out={tmp_path / fault.__name__}"])
        assert exc.value.code == code


LOST_INTERRUPT = """
import signal, sys, time, weakref
signal.signal(signal.SIGINT, signal.default_int_handler)
if sys.argv[1] == "hook":
    from hrcsim import cli
    from hrcsim.app import interrupts; interrupts.redeliver_lost_interrupts()

class Held:
    pass

def callback(ref):
    raise KeyboardInterrupt  # as a Ctrl-C does when it lands in a weakref callback

held = Held()
ref = weakref.ref(held, callback)
try:
    del held  # the callback runs; Python drops what it raises
    t0 = time.time()
    while time.time() - t0 < float(sys.argv[2]):
        time.sleep(0.01)
    print("ran on")
except KeyboardInterrupt:
    print("interrupted")
"""


@pytest.mark.parametrize("mode, wait_s, outcome", [("plain", "1", "ran on"), ("hook", "60", "interrupted")])
def test_an_interrupt_dropped_in_a_callback_is_delivered_again(mode, wait_s, outcome):
    """Without the hook Python drops the KeyboardInterrupt and the program runs on; with it, it stops."""
    p = subprocess.run([sys.executable, "-c", LOST_INTERRUPT, mode, wait_s], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == outcome, (p.stdout, p.stderr)


@pytest.mark.slow
def test_a_reader_that_goes_away_neither_breaks_a_command_nor_loses_its_run(tmp_path):
    """``hrcsim --help | head -1`` and ``hrcsim run ... | head -1``: no traceback, and the run finishes."""
    for args in (["--help"], ["run", "--help"]):
        p = subprocess.run(f"{sys.executable} -m hrcsim.cli {' '.join(args)} | head -1", shell=True,
                           capture_output=True, text=True, timeout=300, executable="/bin/bash")
        assert p.stdout.startswith("usage: hrcsim") and "Error" not in p.stderr, p.stderr
    out = tmp_path / "cell"
    p = subprocess.run(f"set -o pipefail; {sys.executable} -m hrcsim.cli run n_humans=2 dynamics=event quiet=true "
                       f"solver.processes=1 out={out} | head -1", shell=True, capture_output=True, text=True,
                       timeout=600, executable="/bin/bash")
    assert p.returncode == 0 and "Traceback" not in p.stderr and "BrokenPipe" not in p.stderr, p.stderr
    assert (out / "manifest.json").exists()


@pytest.mark.slow
def test_a_logged_run_says_it_compiles_and_keeps_library_chatter_out(tmp_path):
    """Output to a file (not a terminal): the compile notice on stderr at once, no matplotlib INFO line on
    stdout (its font cache is built on a first run: an empty MPLCONFIGDIR)."""
    import os

    env = {**os.environ, "MPLCONFIGDIR": str(tmp_path / "mpl")}
    p = subprocess.run([sys.executable, "-m", "hrcsim.cli", "render", "dynamics=event", "render.frames=false",
                        "render.gif=false", f"out={tmp_path / 'r'}"], capture_output=True, text=True, timeout=600,
                       env=env)
    assert p.returncode == 0, p.stderr
    assert "hrcsim: compiling round functions" in p.stderr
    assert "matplotlib" not in p.stdout and "fontManager" not in p.stdout + p.stderr, p.stdout
