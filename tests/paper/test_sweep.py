"""Sweeps: cells through Hydra's launcher, manifests, resume after a kill, errors before any work."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from hrcsim.run import manifest
from hrcsim.paper import sweep

REPO = Path(__file__).resolve().parents[2]


def _cli_with_sigint(*args) -> list[str]:
    """The ``hrcsim`` command with Python's SIGINT handler, even if started where SIGINT is ignored."""
    code = ("import runpy, signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "runpy.run_module('hrcsim.cli', run_name='__main__', alter_sys=True)")
    return [sys.executable, "-c", code, *args]


def hrcsim(*args, timeout=600):
    return subprocess.run(
        # dynamics=event: these tests are about sweeps, not physics (the default is mjx)
        [sys.executable, "-m", "hrcsim.cli", *args, "dynamics=event"], capture_output=True, text=True,
        timeout=timeout, cwd=REPO,
    )


def sweep_file(tmp_path, text: str) -> Path:
    p = tmp_path / "tiny.yaml"
    p.write_text(text)
    return p


def cell_dirs(root: Path) -> list[Path]:
    return sorted(p.parent for p in root.glob("*/manifest.json"))


# --- sweep files and cell names (no simulation) ----------------------------------------------


@pytest.mark.slow
def test_shipped_sweeps_plan_without_errors():
    for f, n_cells in (("paper_tables", 27), ("sensitivity", 9), ("changing_humans", 21)):
        grids, cells, varying = sweep.plan(sweep.load_spec(REPO / "sweeps" / f"{f}.yaml"), ["n_humans=3"])
        assert len(cells) == n_cells
        assert len({c.name for c in cells}) == n_cells
        assert all(c.n_humans == 3 for c in cells)
    _, cells, _ = sweep.plan(sweep.load_spec(REPO / "sweeps" / "paper_tables.yaml"), ["n_humans=3"])
    assert {c.name for c in cells} >= {"pf0.3_pe0.4_adaptive", "pf0.9_pe0.8_nonadaptive_e035"}
    # The paper's tables run in the paper's own world; the second file runs the same grid in the room.
    assert {c.config["scenario"]["name"] for c in cells} == {"sim2022"}
    assert {c.config["human"]["policy"] for c in cells} == {"sim2022"}
    _, room, _ = sweep.plan(sweep.load_spec(REPO / "sweeps" / "paper_tables_kitting.yaml"), ["n_humans=3"])
    assert len(room) == 27 and {c.config["scenario"]["name"] for c in room} == {"kitting"}
    assert {c.name for c in room} == {c.name for c in cells}
    _, ratio, _ = sweep.plan(sweep.load_spec(REPO / "sweeps" / "time_ratio.yaml"), ["n_humans=3"])
    assert sorted({c.config["scenario"]["robot_time_ratio"] for c in ratio}) == [1, 1.5, 2, 3, 4.5]
    _, cells, _ = sweep.plan(sweep.load_spec(REPO / "sweeps" / "changing_humans.yaml"), [])
    names = {c.name for c in cells}
    assert {"pf0.3_pe0.1_adaptive_drift0.5-pf0.9", "pf0.6_pe0.1_nonadaptive_e0_drift0.5-pe0.8"} <= names
    assert "pf0.3_pe0.1_adaptive" in names  # the constant human beside the drifting one


def test_command_line_sweeps_multiply_and_name_cells(tmp_path):
    spec = sweep.load_spec(sweep_file(tmp_path, "params:\n  human.p_error: [0.1, 0.8]\n"))
    _, cells, varying = sweep.plan(spec, ["seed=0,1", "n_humans=2"])
    assert len(cells) == 4 and "seed" in varying
    assert {c.name for c in cells} == {f"pf0.6_pe{e}_adaptive_seed{s}" for e in ("0.1", "0.8") for s in (0, 1)}
    # the command line wins over the file
    _, cells, _ = sweep.plan(spec, ["human.p_error=0.4"])
    assert [c.name for c in cells] == ["pf0.6_pe0.4_adaptive"]


def test_cell_names_match_in_parent_and_in_hydra_jobs():
    """The resolver that names a job's folder gives the name the sweep command expects."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.create({
        "human": {"p_follow": 0.3, "p_error": 0.1, "drift": {"at_fraction": 0.5, "p_follow": 0.9, "p_error": None}},
        "planner": {"name": "nonadaptive_e0"}, "seed": 2,
        "hydra": {"overrides": {"task": ["human.p_follow=0.3", "seed=2", "planner=nonadaptive_e0"]},
                  "sweep": {"subdir": "${hrcsim_cell:human.p_follow,seed,planner}"}},
    })
    assert cfg.hydra.sweep.subdir == "pf0.3_pe0.1_nonadaptive_e0_drift0.5-pf0.9_seed2"
    assert cfg.hydra.sweep.subdir == sweep.cell_name(cfg, ["human.p_follow", "seed", "planner"],
                                                     list(cfg.hydra.overrides.task))


def test_bad_sweep_file_is_refused(tmp_path):
    with pytest.raises(sweep.SweepError, match=r"parms.*allowed"):
        sweep.load_spec(sweep_file(tmp_path, "parms:\n  human.p_error: [0.1]\n"))
    with pytest.raises(sweep.SweepError, match="empty list"):
        sweep.load_spec(sweep_file(tmp_path, "params:\n  human.p_error: []\n"))


@pytest.mark.parametrize(
    "file_text, overrides, words",
    [
        ("params:\n  human.p_error: [0.1, 0.8]\n", ["human.p_folow=0.3"], ["p_folow"]),
        ("params:\n  human.p_error: [0.1, 0.8]\n", ["human.p_error=0.1,1.4"], ["human.p_error=1.4", "[0, 1]"]),
        ("params:\n  human.p_folow: [0.1, 0.8]\n", [], ["p_folow"]),
        ("params:\n  human.p_follow: [0.3, 1.5]\n", [], ["human.p_follow=1.5", "[0, 1]"]),
        ("params:\n  planner: [adaptive, greedy]\n", [], ["greedy"]),
    ],
)
@pytest.mark.slow
def test_bad_config_fails_before_any_cell_runs(tmp_path, file_text, overrides, words):
    out = tmp_path / "sweep"
    p = hrcsim("sweep", str(sweep_file(tmp_path, file_text)), *overrides, "n_humans=2", f"out={out}", timeout=120)
    assert p.returncode != 0
    msg = p.stdout + p.stderr
    assert "Traceback" not in msg
    for w in words:
        assert w in msg, msg
    assert not out.exists()  # nothing ran, nothing was written


def test_manifest_verifies_and_detects_changes(tmp_path):
    d = tmp_path / "cell"
    d.mkdir()
    ep = d / "episodes.parquet"
    pd.DataFrame({"x": [1, 2, 3]}).to_parquet(ep)
    cfg = {"n_humans": 3, "seed": 0, "human": {"p_follow": 0.3}, "out": "/somewhere", "batch_size": 7}
    manifest.write(d, cfg, [ep])
    h = manifest.config_hash(cfg)
    assert manifest.verify(d, h).ok
    # keys that only change how a cell runs do not change its hash
    assert manifest.config_hash(cfg | {"out": None, "batch_size": 64, "quiet": True}) == h
    assert not manifest.verify(d, manifest.config_hash(cfg | {"seed": 1})).ok
    with open(ep, "r+b") as f:  # same size, one byte changed
        f.seek(10)
        b = f.read(1)
        f.seek(10)
        f.write(bytes([b[0] ^ 0xFF]))
    v = manifest.verify(d, h)
    assert not v.ok and "checksum" in v.reason
    ep.unlink()
    assert "missing" in manifest.verify(d, h).reason
    (d / "manifest.json").write_text("{not json")
    assert not manifest.verify(d, h).ok


# --- real sweeps (each process pays JAX start-up) --------------------------------------------


@pytest.mark.slow
def test_joblib_sweep_writes_cells_and_a_report(tmp_path):
    out = tmp_path / "sweep"
    f = sweep_file(tmp_path, "params:\n  human.p_error: [0.1, 0.8]\n")
    p = hrcsim("sweep", str(f), "n_humans=4", f"out={out}", "quiet=true", "hydra/launcher=local",
               "hydra.launcher.n_jobs=2")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "Joblib" in p.stdout + p.stderr  # through the joblib launcher
    assert "[sweep] cells 2/2 done" in p.stderr and "episodes/s" in p.stderr
    dirs = cell_dirs(out)
    assert [d.name for d in dirs] == ["pf0.6_pe0.1_adaptive", "pf0.6_pe0.8_adaptive"]
    for d, pe in zip(dirs, (0.1, 0.8)):
        m = json.loads((d / "manifest.json").read_text())
        assert manifest.verify(d, m["config_hash"]).ok
        assert m["rows"] == 4 and m["seed"] == 0 and m["version"]
        assert "human.p_error=" + str(pe) in m["overrides"]
        ep = pd.read_parquet(d / "episodes.parquet")
        assert len(ep) == 4 and (ep.p_error == pe).all()
    rec = json.loads((out / "sweep.json").read_text())
    assert rec["status"] == "finished" and rec["missing"] == [] and rec["wall_s"] > 0

    from hrcsim.paper import report

    report.build(out)
    for name in ("table3.md", "table4.md", "table3.tex", "table4.tex", "findings.md", "cells.md"):
        assert (out / name).stat().st_size > 0
    assert "(4)" in (out / "table3.md").read_text()
    pngs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert {"beliefs_by_pfollow.png", "cumulative_assigned_by_perror.png", "color_split.png"} <= set(pngs)


@pytest.mark.slow
def test_killed_sweep_resumes_and_keeps_finished_cells(tmp_path):
    out = tmp_path / "sweep"
    # the second cell is three batches long: the kill lands while it runs
    f = sweep_file(tmp_path, "params:\n  n_humans: [4, 12]\n")
    args = [sys.executable, "-m", "hrcsim.cli", "sweep", str(f), f"out={out}", "batch_size=4", "quiet=true",
            "dynamics=event"]
    proc = subprocess.Popen(args, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    first = out / "pf0.6_pe0.1_adaptive_n_humans4" / "manifest.json"
    second = out / "pf0.6_pe0.1_adaptive_n_humans12" / "manifest.json"
    try:
        t0 = time.time()
        while not first.exists():
            assert proc.poll() is None, "the sweep ended before its first cell was written"
            assert time.time() - t0 < 300
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and anything it started
        proc.wait()
    st = first.stat()
    assert not second.exists(), "the kill came too late to test a resume"

    p = hrcsim("sweep", str(f), f"out={out}", "batch_size=4", "quiet=true")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "1 already done" in p.stdout
    st2 = first.stat()
    assert (st2.st_mtime_ns, st2.st_ctime_ns, st2.st_ino) == (st.st_mtime_ns, st.st_ctime_ns, st.st_ino)
    dirs = cell_dirs(out)
    assert [d.name for d in dirs] == ["pf0.6_pe0.1_adaptive_n_humans12", "pf0.6_pe0.1_adaptive_n_humans4"]
    for d, n in zip(dirs, (12, 4)):
        assert manifest.verify(d).ok
        assert len(pd.read_parquet(d / "episodes.parquet")) == n
        assert not list(d.glob(".*.tmp-*"))
    rec = json.loads((out / "sweep.json").read_text())
    assert rec["resumed"] == ["pf0.6_pe0.1_adaptive_n_humans4"]
    assert rec["computed"] == ["pf0.6_pe0.1_adaptive_n_humans12"]
    assert len(list(out.glob("*/episodes.parquet"))) == 2  # every cell exactly once


@pytest.mark.slow
def test_run_multirun_cells_have_manifests_and_are_reported(tmp_path):
    from hrcsim.paper import report

    out = tmp_path / "mr"
    p = hrcsim("run", "-m", "human.p_error=0.1,0.8", "n_humans=4", "--trust", f"hydra.sweep.dir={out}", "quiet=true")  # Hydra's own folder option
    assert p.returncode == 0, p.stdout + p.stderr
    assert sorted(d.name for d in cell_dirs(out)) == ["0", "1"]  # Hydra's numbered folders
    m = json.loads((out / "1" / "manifest.json").read_text())
    assert "human.p_error=0.8" in m["overrides"] and m["cell"]["p_error"] == 0.8
    # a second run skips both cells
    p = hrcsim("run", "-m", "human.p_error=0.1,0.8", "n_humans=4", "--trust", f"hydra.sweep.dir={out}", "quiet=true")  # Hydra's own folder option
    assert p.stdout.count("skipped") == 2, p.stdout
    r = report.build(out, figures=False)
    assert {c.human for c in r["collection"].cells} == {"pf0.6_pe0.1", "pf0.6_pe0.8"}


@pytest.mark.slow
def test_sigint_sweep_exits_cleanly_and_resumes_only_missing_cells(tmp_path):
    out = tmp_path / "sweep"
    # the second cell is ten batches long: the interrupt lands while its tables are half streamed
    f = sweep_file(tmp_path, "params:\n  n_humans: [4, 40]\n")
    args = _cli_with_sigint("sweep", str(f), f"out={out}", "batch_size=4", "quiet=true", "solver.processes=1",
                            "dynamics=event")
    proc = subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    first = out / "pf0.6_pe0.1_adaptive_n_humans4"
    second = out / "pf0.6_pe0.1_adaptive_n_humans40"
    try:
        t0 = time.time()
        while not list(second.glob(".episodes.parquet.tmp-*")):
            assert proc.poll() is None, "the sweep ended before the second cell was half written"
            assert time.time() - t0 < 300
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the whole process group
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, (proc.returncode, stdout[-3000:], stderr[-6000:])
    assert "Traceback" not in stdout + stderr, stderr[-6000:]
    assert "interrupted" in stderr and "missing: pf0.6_pe0.1_adaptive_n_humans40" in stdout, stdout + stderr
    assert manifest.verify(first).ok
    # nothing half-written in the interrupted cell: no temp file, no final table, no manifest
    assert not list(second.glob(".*.tmp-*")) and not list(second.glob("*.parquet"))
    assert not (second / "manifest.json").exists()
    rec = json.loads((out / "sweep.json").read_text())
    assert rec["status"] == "interrupted" and rec["missing"] == [second.name]
    st = (first / "manifest.json").stat()

    p = hrcsim("sweep", str(f), f"out={out}", "batch_size=4", "quiet=true", "solver.processes=1")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "1 already done" in p.stdout
    st2 = (first / "manifest.json").stat()
    assert (st2.st_mtime_ns, st2.st_ino) == (st.st_mtime_ns, st.st_ino)  # verified, not recomputed
    rec = json.loads((out / "sweep.json").read_text())
    assert rec["resumed"] == [first.name] and rec["computed"] == [second.name] and rec["missing"] == []
    assert manifest.verify(second).ok and len(pd.read_parquet(second / "episodes.parquet")) == 40


@pytest.mark.slow
def test_resumed_sweep_recomputes_a_corrupt_cell(tmp_path):
    out = tmp_path / "sweep"
    f = sweep_file(tmp_path, "params:\n  human.p_error: [0.1, 0.8]\n")
    common = (f"out={out}", "n_humans=3", "quiet=true", "solver.processes=1")
    assert hrcsim("sweep", str(f), *common).returncode == 0
    good, bad = out / "pf0.6_pe0.1_adaptive", out / "pf0.6_pe0.8_adaptive"
    st = (good / "manifest.json").stat()
    with open(bad / "actions.parquet", "r+b") as fh:  # same size, one byte changed
        fh.seek(20)
        b = fh.read(1)
        fh.seek(20)
        fh.write(bytes([b[0] ^ 0xFF]))
    assert "checksum" in manifest.verify(bad).reason
    p = hrcsim("sweep", str(f), *common)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "1 already done" in p.stdout
    assert (good / "manifest.json").stat().st_mtime_ns == st.st_mtime_ns
    assert manifest.verify(bad).ok


def test_a_value_swept_twice_is_one_cell_run_once(tmp_path, capsys):
    """[0.3, 0.30] in a file, seed=0,1,0 on the command line: each cell once, said, so no two jobs share a folder."""
    spec = sweep.load_spec(sweep_file(tmp_path, "params:\n  human.p_follow: [0.3, 0.30, 0.6]\n"))
    grids, cells, _ = sweep.plan(spec, ["seed=0,1,0"])
    assert sorted(c.name for c in cells) == sorted(f"pf{p}_pe0.1_adaptive_seed{s}" for p in ("0.3", "0.6") for s in (0, 1))
    jobs = [j for g in grids for j in sweep.expand(g)]
    assert len(jobs) == len(cells) == 4  # what Hydra launches: one job per cell
    out = capsys.readouterr().out
    assert "human.p_follow: 3 values name 2 cells" in out and "seed: 3 values name 2 cells" in out


def test_two_grids_that_name_one_cell_are_refused(tmp_path):
    spec = sweep.load_spec(sweep_file(tmp_path, "grids:\n  - {human.p_follow: [0.3, 0.6]}\n  - {human.p_follow: [0.6]}\n"))
    with pytest.raises(sweep.SweepError, match=r"two jobs of the sweep are one cell \(pf0.6_pe0.1_adaptive\)"):
        sweep.plan(spec, [])
