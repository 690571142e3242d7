"""Output safety: one writer per out= folder, writability checked before any work, no silent
replacement of another config's results, and nothing written outside out= (hrcsim.app.output).

Every command goes through the real CLI in a fresh working folder: ``n_humans=2``,
``dynamics=event`` keep each run to seconds.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hrcsim.run import manifest

REPO = Path(__file__).resolve().parents[2]
FAST = ("n_humans=2", "dynamics=event", "quiet=true", "solver.processes=1")
STARTED = "hrcsim run: planner="  # the line a run prints when its simulation starts
STUDY_DEV = REPO.parent / "shared" / "study" / "dev"
# hrcsim.app.output's file names, spelt out: the tests of the CLI import no app module
LOCK, HOLDER, RECORD = ".hrcsim-lock", ".hrcsim-lock.json", "hrcsim-output.json"


def cli(*args) -> list[str]:
    return [sys.executable, "-m", "hrcsim.cli", *args]


def hrcsim(*args, cwd: Path):
    cwd.mkdir(parents=True, exist_ok=True)
    p = subprocess.run(cli(*args), capture_output=True, text=True, cwd=cwd, timeout=600)
    p.msg = p.stdout + p.stderr
    return p


def assert_cwd_clean(cwd: Path) -> None:
    """Nothing in the working folder: no ./results, no Hydra run folder, no .hydra."""
    assert sorted(os.listdir(cwd)) == [], sorted(os.listdir(cwd))


def verified(folder: Path) -> dict:
    m = json.loads((folder / "manifest.json").read_text())
    assert manifest.verify(folder, m["config_hash"]).ok, manifest.verify(folder, m["config_hash"]).reason
    return m


# --- one writer per folder -------------------------------------------------------------------


@pytest.mark.slow
def test_two_runs_started_together_on_one_out_one_is_refused_naming_the_holder(tmp_path):
    out = tmp_path / "cell"
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    ns = (2, 3)  # different configs: the manifest tells whose files are there
    procs = [subprocess.Popen(cli("run", f"n_humans={n}", "dynamics=event", "quiet=true", "solver.processes=1",
                                  f"out={out}"), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for n in ns]
    res = [(p, *p.communicate(timeout=600)) for p in procs]
    codes = sorted(p.returncode for p, _, _ in res)
    assert codes == [0, 2], [(p.returncode, o, e) for p, o, e in res]
    (win, wout, _), (lose, lout, lerr) = sorted(res, key=lambda r: r[0].returncode)
    n_win = ns[procs.index(win)]
    # the second is refused at once, naming the holder, and did no work
    assert "Traceback" not in lout + lerr
    assert f"out={out} is in use by another hrcsim: pid {win.pid} on " in lerr, lerr
    assert f"n_humans={n_win}" in lerr and "started 20" in lerr
    assert STARTED not in lout
    # the first's files are whole and its manifest verifies, for its own config
    assert STARTED in wout
    m = verified(out)
    assert m["n_humans"] == n_win and m["rows"] == n_win
    assert not (out / HOLDER).exists()  # the lock's side file goes with the lock
    assert_cwd_clean(cwd)


@pytest.mark.slow
def test_a_folder_held_by_another_process_is_refused_for_every_command(tmp_path):
    """The lock taken here, in the test's process: run, study, render, replay and sweep all refuse it."""
    from hrcsim.app import output

    out = tmp_path / "held"
    cwd = tmp_path / "cwd"
    sweep_file = tmp_path / "one.yaml"
    sweep_file.write_text("params:\n  human.p_error: [0.1]\n")
    output.acquire(out, f"out={out}")
    try:
        h = json.loads((out / HOLDER).read_text())
        assert h["pid"] == os.getpid() and h["host"] and h["started"] and h["command"]
        commands = [
            ("run", *FAST, f"out={out}"),
            ("study", *FAST, "study.p_follow=[0.3]", "study.p_error=[0.1]", "study.planners=[adaptive]", f"out={out}"),
            ("render", "dynamics=event", "render.frames=false", "render.gif=false", f"out={out}"),
            ("sweep", str(sweep_file), *FAST, f"out={out}"),
            ("run", "-m", "human.p_error=0.1,0.8", *FAST, f"out={out}"),
        ]
        if STUDY_DEV.is_dir():
            commands.append(("replay", f"data={STUDY_DEV}", f"out={out}", "effects=false"))
        for args in commands:
            p = hrcsim(*args, cwd=cwd)
            assert p.returncode == 2, (args, p.msg)
            assert "Traceback" not in p.msg and f"is in use by another hrcsim: pid {os.getpid()}" in p.msg, p.msg
            assert sorted(os.listdir(out)) == [LOCK, HOLDER], (args, os.listdir(out))
            assert_cwd_clean(cwd)
    finally:
        output.release(out)
    assert not (out / HOLDER).exists()


def test_a_held_folder_is_refused_before_jax_is_imported(tmp_path):
    """The refusal comes in about a second, not after JAX's import (seconds on this machine)."""
    import subprocess
    import sys

    from hrcsim.app import output

    out = tmp_path / "held"
    output.acquire(out, f"out={out}")
    try:
        for command in ("run", "study", "render"):
            p = subprocess.run([sys.executable, "-X", "importtime", "-m", "hrcsim.cli", command, *FAST, f"out={out}"],
                               capture_output=True, text=True, timeout=300, cwd=tmp_path)
            assert p.returncode == 2 and "is in use by another hrcsim" in p.stderr, p.stderr[-2000:]
            imported = {line.split("|")[-1].strip() for line in p.stderr.splitlines() if line.startswith("import time:")}
            assert "jax" not in imported and "hrcsim.app" in imported, command
    finally:
        output.release(out)


def test_a_cell_inside_a_folder_another_command_holds_is_refused(tmp_path):
    """A run into a cell of a running sweep (one the sweep has not reached yet) is refused; the sweep's own
    jobs, in its process or in a launcher's (``SWEEP_ENV``), may lock their cells."""
    import subprocess
    import sys

    from hrcsim.app import output

    root = tmp_path / "sweep"
    output.acquire(root, "the sweep")
    try:
        p = subprocess.run([sys.executable, "-m", "hrcsim.cli", "run", *FAST, f"out={root / 'cell'}"],
                           capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert p.returncode == 2 and f"lies in {root.resolve()}, which is in use by another hrcsim" in p.stderr, p.stderr
        assert not (root / "cell").exists() or not any((root / "cell").iterdir())
        output.release(output.acquire(root / "mine", "a cell of this process"))  # this process's own
    finally:
        output.release(root)
    env = {**os.environ, output.SWEEP_ENV: str(root.resolve())}
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from hrcsim.app import output; "
                               f"output.acquire({str(root)!r}, 'x'); print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        code = ("import os; from hrcsim.app import output; "
                f"output.release(output.acquire({str(root / 'job')!r}, 'a job'))")
        assert subprocess.run([sys.executable, "-c", code], env=env, timeout=60).returncode == 0  # a job of it
        assert subprocess.run([sys.executable, "-c", code], timeout=60, capture_output=True).returncode != 0
    finally:
        holder.kill()
        holder.wait()


def test_the_lock_is_reentrant_in_a_process_and_released_with_its_last_hold(tmp_path):
    from hrcsim.app import output

    out = tmp_path / "x"
    with output.claim(out, f"out={out}", "run", {"seed": 0}) as c:
        assert c.folder == out.resolve() and output.held(out)
        with output.claim(out, f"out={out}", "run", {"seed": 0}):  # the callback's hold, then the task's
            assert output.held(out)
        assert output.held(out)
    assert not output.held(out) and not (out / HOLDER).exists()
    # another process can take it now
    code = f"from hrcsim.app import output; output.acquire({str(out)!r}, 'x'); print('ok')"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "ok"


# --- writability, before any work ------------------------------------------------------------


SYS_OUT = Path("/sys/hrcsim-test-out")


def _sys_refuses() -> bool:
    """Whether a folder under /sys cannot be made here (sysfs refuses it, even to root)."""
    try:
        SYS_OUT.mkdir()
    except OSError:
        return True
    SYS_OUT.rmdir()
    return False


def _unwritable(tmp_path: Path) -> list[tuple[str, Path]]:
    cases = []
    f = tmp_path / "a_file"
    f.write_text("keep me\n")
    cases.append(("an existing file", f))
    cases.append(("a path under a file", Path("/dev/null/x")))
    if _sys_refuses():
        cases.append(("a folder that cannot be made", SYS_OUT))  # sysfs: EPERM even for root
    if os.geteuid() != 0:
        ro = tmp_path / "read_only"
        ro.mkdir()
        ro.chmod(0o555)
        cases.append(("a read-only folder", ro))
    return cases


def test_unwritable_out_is_refused_before_any_work(tmp_path):
    cwd = tmp_path / "cwd"
    for what, bad in _unwritable(tmp_path):
        p = hrcsim("run", *FAST, f"out={bad}", cwd=cwd)
        assert p.returncode == 2, (what, p.msg)
        assert "Traceback" not in p.msg and f"out={bad}" in p.msg.replace("'", ""), (what, p.msg)
        assert STARTED not in p.stdout, (what, p.stdout)  # refused before the simulation started
        assert_cwd_clean(cwd)
    assert (tmp_path / "a_file").read_text() == "keep me\n"
    assert not SYS_OUT.exists()


@pytest.mark.parametrize("command", ["study", "render", "replay", "sweep", "run -m"])
@pytest.mark.slow
def test_every_command_refuses_an_unwritable_out_before_any_work(tmp_path, command):
    cwd = tmp_path / "cwd"
    bad = SYS_OUT if _sys_refuses() else Path("/dev/null/x")
    one = tmp_path / "one.yaml"
    one.write_text("params:\n  human.p_error: [0.1]\n")
    args = {
        "study": ("study", *FAST, "study.p_follow=[0.3]", "study.p_error=[0.1]", "study.planners=[adaptive]"),
        "render": ("render", "dynamics=event", "render.frames=false", "render.gif=false"),
        "replay": ("replay", f"data={STUDY_DEV}", "effects=false"),
        "sweep": ("sweep", str(one), *FAST),
        "run -m": ("run", "-m", "human.p_error=0.1,0.8", *FAST),
    }[command]
    if command == "replay":
        if not STUDY_DEV.is_dir():
            pytest.skip(f"no study data at {STUDY_DEV}")
        bad = Path("/dev/null/x")  # replay has no config schema: its own check sees every bad path
    p = hrcsim(*args, f"out={bad}", cwd=cwd)
    assert p.returncode == 2, p.msg
    assert "Traceback" not in p.msg and f"out={bad}" in p.msg.replace("'", ""), p.msg
    assert "episodes/s" not in p.msg and "replayed" not in p.msg and "wrote" not in p.msg
    assert_cwd_clean(cwd)


# --- no silent replacement -------------------------------------------------------------------


@pytest.mark.slow
def test_other_config_over_out_is_refused_unless_overwrite(tmp_path):
    out, cwd = tmp_path / "cell", tmp_path / "cwd"
    assert hrcsim("run", *FAST, "seed=0", f"out={out}", cwd=cwd).returncode == 0
    m0 = verified(out)
    st = (out / "manifest.json").stat()

    before = sorted(os.listdir(out))
    p = hrcsim("run", *FAST, "seed=1", f"out={out}", cwd=cwd)
    assert p.returncode == 2 and "Traceback" not in p.msg, p.msg
    assert sorted(os.listdir(out)) == before  # nothing written, not even Hydra's files
    assert f"out={out} holds the results of another config (manifest.json of " in p.stderr, p.stderr
    assert "seed: 0 -> 1" in p.stderr and "episodes.parquet" in p.stderr and "overwrite=true" in p.stderr
    assert "--force" in p.stderr and STARTED not in p.stdout
    st2 = (out / "manifest.json").stat()
    assert (st2.st_mtime_ns, st2.st_ino) == (st.st_mtime_ns, st.st_ino) and verified(out) == m0

    p = hrcsim("run", *FAST, "seed=1", "overwrite=true", f"out={out}", cwd=cwd)
    assert p.returncode == 0, p.msg
    assert "overwrite=true: replacing the results of another config" in p.stdout and "seed: 0 -> 1" in p.stdout
    assert verified(out)["seed"] == 1

    # the same config is still "complete, skipped" (resume), whatever the execution keys; --force
    # replaces another config's results, it does not recompute a finished cell
    p = hrcsim("run", *FAST, "seed=1", "batch_size=1", "--force", f"out={out}", cwd=cwd)
    assert p.returncode == 0 and "is complete (manifest verified), skipped" in p.stdout, p.msg
    assert_cwd_clean(cwd)


@pytest.mark.slow
def test_a_partial_folder_without_a_manifest_is_recomputed_and_said_so(tmp_path):
    out, cwd = tmp_path / "cell", tmp_path / "cwd"
    out.mkdir()
    (out / "episodes.parquet").write_bytes(b"half a file")  # a crashed run's leftovers
    p = hrcsim("run", *FAST, f"out={out}", cwd=cwd)
    assert p.returncode == 0, p.msg
    assert "holds files but no record of a finished run" in p.stdout and "episodes.parquet" in p.stdout
    assert verified(out)["rows"] == 2


@pytest.mark.slow
def test_study_and_render_refuse_to_replace_another_configs_output(tmp_path):
    cwd = tmp_path / "cwd"
    pics = tmp_path / "pics"
    r = ("render", "dynamics=event", "render.frames=false", "render.gif=false", "solver.processes=1")
    assert hrcsim(*r, "episode_index=0", f"out={pics}", cwd=cwd).returncode == 0
    rec = json.loads((pics / RECORD).read_text())
    assert rec["command"] == "render" and "gantt.png" in rec["files"]
    st = (pics / "gantt.png").stat()
    p = hrcsim(*r, "episode_index=1", f"out={pics}", cwd=cwd)
    assert p.returncode == 2 and "episode_index: 0 -> 1" in p.stderr and "gantt.png" in p.stderr, p.msg
    assert (pics / "gantt.png").stat().st_mtime_ns == st.st_mtime_ns
    # a run into a render's folder is another command's results
    p = hrcsim("run", *FAST, f"out={pics}", cwd=cwd)
    assert p.returncode == 2 and "another command, hrcsim render" in p.stderr, p.msg
    assert hrcsim(*r, "episode_index=1", "--force", f"out={pics}", cwd=cwd).returncode == 0
    assert json.loads((pics / RECORD).read_text())["config"]["episode_index"] == 1
    assert_cwd_clean(cwd)


@pytest.mark.slow
def test_a_sweep_refuses_cells_of_another_config_and_locks_its_folder(tmp_path):
    cwd, out = tmp_path / "cwd", tmp_path / "sweep"
    f = tmp_path / "one.yaml"
    f.write_text("params:\n  human.p_error: [0.1]\n")
    assert hrcsim("sweep", str(f), *FAST, f"out={out}", cwd=cwd).returncode == 0
    cell = out / "pf0.6_pe0.1_adaptive"
    assert verified(cell)["n_humans"] == 2
    p = hrcsim("sweep", str(f), *FAST, "n_humans=3", f"out={out}", cwd=cwd)
    assert p.returncode == 2 and "1 of 1 cell folders hold the results of another config" in p.stderr, p.msg
    assert "pf0.6_pe0.1_adaptive" in p.stderr and "n_humans: 2 -> 3" in p.stderr
    assert verified(cell)["n_humans"] == 2
    p = hrcsim("sweep", str(f), *FAST, "n_humans=3", "--force", f"out={out}", cwd=cwd)
    assert p.returncode == 0, p.msg
    assert verified(cell)["n_humans"] == 3
    assert_cwd_clean(cwd)


# --- nothing outside out= --------------------------------------------------------------------


@pytest.mark.slow
def test_no_results_folder_in_the_working_folder_when_out_is_given(tmp_path):
    cwd = tmp_path / "cwd"
    out = tmp_path / "cell"
    p = hrcsim("run", *FAST, f"out={out}", cwd=cwd)
    assert p.returncode == 0, p.msg
    assert_cwd_clean(cwd)
    assert not (out / ".hydra").exists()  # the manifest holds the config; Hydra's copy is not written
    verified(out)
    # a refused run writes nothing (refused for another config: test_other_config_over_out...; for a
    # held folder: test_a_folder_held...); one whose config is wrong does not even make out=
    p = hrcsim("run", "n_humans=0", "dynamics=event", f"out={tmp_path / 'never'}", cwd=cwd)
    assert p.returncode == 2 and not (tmp_path / "never").exists()
    assert_cwd_clean(cwd)
    # -m: Hydra's sweep folder is out= itself, its cells out=/<job number>
    mr = tmp_path / "mr"
    p = hrcsim("run", "-m", "human.p_error=0.1,0.8", *FAST, f"out={mr}", cwd=cwd)
    assert p.returncode == 0, p.msg
    assert_cwd_clean(cwd)
    assert [verified(mr / d)["cell"]["p_error"] for d in ("0", "1")] == [0.1, 0.8]
    assert (mr / "multirun.yaml").exists() and not list(mr.glob("*/.hydra"))
