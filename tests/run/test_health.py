"""Silent degradations, injected: each shows in the summary, in the manifest and in the exit code.

Every run goes through ``hrcsim run``'s cell task in this process (``run_cell``, through the CLI's
guard that turns a ``UserError`` into exit code 2), with a few humans under dynamics=event."""

from __future__ import annotations

import pytest

import json

import pandas as pd

from hrcsim import cli
from hrcsim.app import run as app_run
from hrcsim.app.configs import compose
from hrcsim.paper import report
from hrcsim.run import manifest, simulate

BASE = ("dynamics=event", "n_humans=2", "solver.processes=1", "quiet=true")


def run_cell(out, *overrides) -> int:
    """``hrcsim run`` of one cell into ``out``: its exit code as the CLI gives it."""
    cfg = compose([*BASE, f"out={out}", *overrides])
    try:
        cli._guarded(app_run.run_cell, cfg)
    except SystemExit as exc:
        return int(exc.code)
    return 0


def read_manifest(out) -> dict:
    return json.loads((out / manifest.NAME).read_text())


def config_hash(out, *overrides) -> str:
    return manifest.config_hash(manifest.config_dict(compose([*BASE, f"out={out}", *overrides])))


@pytest.mark.slow
def test_fallback_plans_past_the_allowed_share_fail_the_run_after_writing(tmp_path, capsys):
    """A tiny solver budget: every decision gets the greedy plan, and the human is assigned nothing."""
    out = tmp_path / "sweep" / "cell"
    tiny = "solver.deterministic_limit=1e-7"
    assert run_cell(out, tiny) == 2
    text = capsys.readouterr()
    assert "solved (" in text.out and "by the greedy fallback" in text.out  # the summary line counts them
    assert "health: DEGRADED" in text.out and "greedy fallback plans (100.0%, allowed 0%)" in text.out
    assert "degraded run" in text.err and "solver.max_fallback_share" in text.err
    m = read_manifest(out)
    h = m["health"]
    assert m["format"] == "hrcsim-cell/1+degraded" and h["status"] == "degraded"
    assert m["config_hash"] is None and m["degraded_config_hash"] == config_hash(out, tiny)
    assert h["fallback_plans"] == h["decisions"] > 0 and h["fallback_share"] == 1.0
    assert (out / "episodes.parquet").is_file()  # the results are written
    # Not a finished cell: a sweep recomputes it, the report leaves it out and says why.
    assert not manifest.verify(out, config_hash(out, tiny))
    col = report.collect(tmp_path / "sweep")
    assert not col.cells and col.skipped[0][1].startswith("degraded run: ") and "greedy fallback" in col.skipped[0][1]
    assert run_cell(out, tiny) == 2 and "skipped" not in capsys.readouterr().out  # recomputed, degraded again
    # Accepted fallback plans: a warning, a clean manifest, exit 0, and resume skips the cell.
    ok = "solver.max_fallback_share=1"
    assert run_cell(out, tiny, ok) == 0
    text = capsys.readouterr().out
    assert "health: ok" in text and "WARNING: " in text and "accepted: solver.max_fallback_share=1" in text
    m = read_manifest(out)
    assert m["format"] == manifest.FORMAT and m["health"]["status"] == "ok" and m["health"]["warnings"]
    assert manifest.verify(out, config_hash(out, tiny, ok))
    assert run_cell(out, tiny, ok) == 0 and "skipped" in capsys.readouterr().out


def test_a_bad_fallback_share_fails_before_the_run(tmp_path, capsys):
    assert run_cell(tmp_path / "c", "solver.max_fallback_share=1.5") == 2
    assert "solver.max_fallback_share=1.5" in capsys.readouterr().err
    assert not (tmp_path / "c" / "episodes.parquet").exists()


def test_episodes_at_the_round_cap_end_as_round_cap_and_fail_the_run(tmp_path, capsys, monkeypatch):
    """The host loop's cap on rounds (episode.max_events, injected smaller): no episode stays 'running'."""
    monkeypatch.setattr(simulate, "max_rounds", lambda cfg: 2, raising=False)
    out = tmp_path / "cell"
    assert run_cell(out) == 2
    text = capsys.readouterr()
    assert "round_cap=2" in text.out and "2 episodes at the round cap" in text.out
    assert "still running when their batch reached the round cap" in text.err
    ep = pd.read_parquet(out / "episodes.parquet")
    assert set(ep.status) == {"round_cap"}
    m = read_manifest(out)
    assert m["format"] == "hrcsim-cell/1+degraded" and m["health"]["round_capped_episodes"] == 2
    assert m["health"]["statuses"] == {"round_cap": 2}


def test_wall_clock_limited_plans_are_counted_and_fail_the_run(tmp_path, capsys):
    """A wall-clock limit far below any solve: every plan is cut short by the backstop, not by the
    deterministic limit (fallback plans accepted, so that only the wall clock degrades the run)."""
    out = tmp_path / "cell"
    assert run_cell(out, "solver.time_limit_s=1e-6") == 2
    assert "wall-clock backstop" in capsys.readouterr().err
    assert run_cell(out, "solver.time_limit_s=1e-6", "solver.max_fallback_share=1") == 2
    text = capsys.readouterr()
    assert "plans cut short by the wall clock" in text.out and "0 plans cut short" not in text.out
    assert "wall-clock backstop" in text.err and "may not repeat" in text.err
    ep = pd.read_parquet(out / "episodes.parquet")
    assert (ep.n_wall_limited_plans > 0).all() and ep.n_wall_limited_plans.sum() == ep.n_decisions.sum()
    h = read_manifest(out)["health"]
    assert h["status"] == "degraded" and h["wall_limited_plans"] == int(ep.n_wall_limited_plans.sum())


def test_a_degraded_cell_is_not_verified_and_says_why(tmp_path):
    """Re-running over a degraded cell names the degradation, not an unreadable manifest."""
    import json

    from hrcsim.run import manifest

    (tmp_path / manifest.NAME).write_text(json.dumps(
        {"format": manifest.FORMAT + manifest.DEGRADED_SUFFIX, "health": {"problems": ["3 greedy fallback plans"]}}))
    v = manifest.verify(tmp_path, "abc")
    assert not v.ok and "degraded" in v.reason and "3 greedy fallback plans" in v.reason
    (tmp_path / manifest.NAME).write_text("{not json")
    assert manifest.verify(tmp_path, "abc").reason == "manifest unreadable"


@pytest.mark.slow
def test_a_cell_whose_episodes_time_out_is_degraded_not_reported_as_zeros(tmp_path, capsys):
    """Every episode stops at a 300 s cap: the run says so, exits 2, and the report leaves the cell out."""
    out = tmp_path / "short"
    assert run_cell(out, "episode.timeout_s=300") == 2
    text = capsys.readouterr()
    assert "health: DEGRADED" in text.out and "2 of 2 episodes (100.0%) did not complete the task (timeout=2)" in text.out
    assert "episode.max_unfinished_share=0.05" in text.err
    m = read_manifest(out)
    assert m["format"] == manifest.FORMAT + manifest.DEGRADED_SUFFIX and m["health"]["statuses"] == {"timeout": 2}
    assert not manifest.verify(out)
    # accepted when asked: a warning, and a cell that verifies
    ok = tmp_path / "accepted"
    assert run_cell(ok, "episode.timeout_s=300", "episode.max_unfinished_share=1") == 0
    assert "WARNING: 2 of 2 episodes" in capsys.readouterr().out and manifest.verify(ok)
