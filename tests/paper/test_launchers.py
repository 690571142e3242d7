"""Sweeps through the cluster launchers (issue 15): Ray and submitit, killed and resumed.

Each test runs the same 4-cell sweep through a real launcher, kills its driver as soon as the
first cell's manifest appears, runs the same command again, and checks that every cell was
written exactly once and that its Parquet files are byte for byte those of a joblib run of the
sweep. The Ray test starts its own two-CPU Ray cluster on the loopback address; the submitit
test uses submitit's local executor (what ``submitit_slurm`` does on a cluster, as local
processes).
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from filelock import FileLock, Timeout

from hrcsim.run import manifest

pytest.importorskip("hydra_plugins.hydra_joblib_launcher")

REPO = Path(__file__).resolve().parents[2]
# Uneven cells (batch_size=4: one batch and four): a kill after the first manifest lands while
# the larger cells still run, whichever launcher order.
SWEEP = "params:\n  human.p_error: [0.1, 0.8]\n  n_humans: [4, 16]\n"
COMMON = ["dynamics=event", "batch_size=4", "quiet=true", "solver.processes=1"]
TABLES = ("episodes.parquet", "trajectories.parquet", "actions.parquet")
CELLS = [f"pf0.6_pe{pe}_adaptive_n_humans{n}" for pe in ("0.1", "0.8") for n in (16, 4)]
START_S = 300  # the first manifest, at the latest
LOCK_FREE_S = 120  # a killed driver's cells are stopped by then
RAY_TOKEN = secrets.token_hex(32)  # the test cluster's authentication token


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    # Ray's single-machine mode: every Ray process (head, workers, the driver) stays on 127.0.0.1
    # instead of replacing it with the machine's outward address.
    env["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    # Ray's token authentication (on by default in the pinned Ray): the head and every driver share this
    # run's token (without one `ray start` refuses to start and `ray.init` to connect).
    env["RAY_AUTH_MODE"] = "token"
    env["RAY_AUTH_TOKEN"] = RAY_TOKEN
    return env


def _sweep_cmd(sweep_file: Path, out: Path, *launcher: str) -> list[str]:
    return [sys.executable, "-m", "hrcsim.cli", "sweep", str(sweep_file), f"out={out}", *COMMON, *launcher]


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=REPO, env=_env(), capture_output=True, text=True, timeout=600)


def _tables(root: Path) -> dict:
    return {(d.name, t): (d / t).read_bytes() for d in sorted(root.iterdir()) if d.is_dir() for t in TABLES
            if (d / t).exists()}


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("sweepfile") / "four.yaml"
    p.write_text(SWEEP)
    return p


@pytest.fixture(scope="module")
def joblib_tables(sweep_file, tmp_path_factory) -> dict:
    """The sweep through the joblib launcher (two local processes): the reference files."""
    out = tmp_path_factory.mktemp("joblib") / "sweep"
    p = _run(_sweep_cmd(sweep_file, out, "hydra/launcher=local", "hydra.launcher.n_jobs=2"))
    assert p.returncode == 0, p.stdout + p.stderr
    assert sorted(d.name for d in out.iterdir() if d.is_dir()) == sorted(CELLS)
    return _tables(out)


def _kill_after_first_manifest(cmd: list[str], out: Path, kill) -> str:
    """Start the sweep, kill it (``kill(proc)``) once a cell's manifest is there; that cell's name."""
    proc = subprocess.Popen(cmd, cwd=REPO, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        t0 = time.time()
        while True:
            done = [c for c in CELLS if (out / c / "manifest.json").exists()]
            if done:
                break
            assert proc.poll() is None, "the sweep ended before its first cell was written"
            assert time.time() - t0 < START_S, "no cell finished in time"
            time.sleep(0.05)
    finally:
        kill(proc)
        proc.wait()
    return done[0]


def _wait_until_unlocked(out: Path) -> None:
    """Wait until no process holds a cell folder (a killed driver's cells are stopped)."""
    t0 = time.time()
    for c in CELLS:
        lock_file = out / c / ".hrcsim-lock"
        if not lock_file.exists():
            continue
        while True:
            try:
                with FileLock(str(lock_file)).acquire(timeout=0):
                    break
            except Timeout:
                assert time.time() - t0 < LOCK_FREE_S, f"{c} is still held after the kill"
                time.sleep(0.5)


def _check_resumed(out: Path, first: str, before, resumed: subprocess.CompletedProcess, reference: dict) -> None:
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    done_before = [c for c in CELLS if c in before]
    assert len(done_before) < len(CELLS), "the kill came too late to test a resume"
    assert f"{len(done_before)} already done" in resumed.stdout
    # the cells finished before the kill were not touched again: exactly once
    for c, st in before.items():
        st2 = (out / c / "manifest.json").stat()
        assert (st2.st_mtime_ns, st2.st_ino) == (st.st_mtime_ns, st.st_ino), f"{c} was recomputed"
    rec = json.loads((out / "sweep.json").read_text())
    assert rec["status"] == "finished" and rec["missing"] == []
    assert sorted(rec["resumed"]) == sorted(done_before)
    assert sorted(rec["computed"] + rec["resumed"]) == sorted(CELLS)
    assert first in rec["resumed"]
    for c in CELLS:
        assert manifest.verify(out / c).ok
        assert not list((out / c).glob(".*.tmp-*")), f"{c} kept a temporary file"
    assert sorted(d.name for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")) == sorted(CELLS)
    got = _tables(out)
    assert got.keys() == reference.keys()
    for k in reference:
        assert got[k] == reference[k], f"{k[0]}/{k[1]} differs from the joblib run"


def _manifest_stats(out: Path) -> dict:
    return {c: (out / c / "manifest.json").stat() for c in CELLS if (out / c / "manifest.json").exists()}


# --- Ray -------------------------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def ray_cluster(tmp_path_factory):
    """A two-CPU Ray head on the loopback address, started here and stopped after the test."""
    pytest.importorskip("hydra_plugins.hydra_ray_launcher")
    ray_bin = Path(sys.executable).with_name("ray")
    ray_cmd = [str(ray_bin)] if ray_bin.exists() else [shutil.which("ray") or "ray"]
    port = _free_port()
    temp = tmp_path_factory.mktemp("ray")
    head = subprocess.Popen(
        [*ray_cmd, "start", "--head", "--block", "--num-cpus=2", "--node-ip-address=127.0.0.1",
         f"--port={port}", "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp}"],
        env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    try:
        yield f"127.0.0.1:{port}"
    finally:
        os.killpg(head.pid, signal.SIGTERM)  # the head and the node processes it started
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()


@pytest.mark.slow
def test_ray_sweep_killed_and_resumed_matches_joblib(ray_cluster, sweep_file, joblib_tables, tmp_path):
    out = tmp_path / "sweep"
    cmd = _sweep_cmd(sweep_file, out, "hydra/launcher=ray_cluster", f"hydra.launcher.ray.init.address={ray_cluster}",
                     "hydra.launcher.ray.remote.num_cpus=1")
    # SIGKILL the driver alone: Ray stops the tasks of a job whose driver died.
    first = _kill_after_first_manifest(cmd, out, lambda proc: proc.send_signal(signal.SIGKILL))
    before = _manifest_stats(out)
    _wait_until_unlocked(out)
    resumed = _run(cmd)
    assert "Ray Launcher is launching" in resumed.stdout + resumed.stderr
    _check_resumed(out, first, before, resumed, joblib_tables)


# --- submitit (SLURM's launcher, local executor) ---------------------------------------------


@pytest.mark.slow
def test_submitit_local_sweep_killed_and_resumed_matches_joblib(sweep_file, joblib_tables, tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    out = tmp_path / "sweep"
    cmd = _sweep_cmd(sweep_file, out, "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10")
    # Pre-emption: the driver and every job it started, killed at once.
    first = _kill_after_first_manifest(cmd, out, lambda proc: os.killpg(proc.pid, signal.SIGKILL))
    before = _manifest_stats(out)
    _wait_until_unlocked(out)
    resumed = _run(cmd)
    assert "Submitit 'local' sweep output dir" in resumed.stdout + resumed.stderr
    _check_resumed(out, first, before, resumed, joblib_tables)
