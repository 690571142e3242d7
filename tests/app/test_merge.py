"""Sharded cells (issue 15): ``hrcsim run shard=i/k`` and ``hrcsim merge`` give the whole run's folder."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from hrcsim import config
from hrcsim.run import manifest

REPO = Path(__file__).resolve().parents[2]
TABLES = ("episodes.parquet", "trajectories.parquet", "actions.parquet")
N, K = 7, 3  # shards of 2, 2 and 3 episodes
# solver.cache=false: cache_hits counts plan reuse inside one process, the one column a shard
# cannot share with the whole run; without the cache it is 0 in both and every byte can agree.
CELL = ["dynamics=event", f"n_humans={N}", "human.p_follow=0.3", "human.p_error=0.4", "seed=3", "solver.cache=false",
        "quiet=true"]


def hrcsim(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "hrcsim.cli", *args], capture_output=True, text=True, cwd=REPO,
                          timeout=timeout)


@pytest.mark.parametrize("value, words", [
    ("3/3", ["shard='3/3'", "0 <= i < k <= n_humans"]),
    ("1of3", ["shard='1of3'", "i/k with integers"]),
    ("0/8", ["shard='0/8'", "8 shards of n_humans=7", "allowed"]),
])
def test_a_bad_shard_is_refused_before_any_work(value, words, tmp_path):
    p = hrcsim("run", *CELL, f"shard={value}", f"out={tmp_path / 'x'}")
    assert p.returncode == 2, p.stdout + p.stderr
    for w in words:
        assert w in p.stderr
    assert not (tmp_path / "x").exists()


def test_shard_spans_cover_the_cell_once_in_order():
    for n in (1, 7, 10, 1000):
        for k in range(1, min(n, 9) + 1):
            spans = [config.shard_span(f"{i}/{k}", n) for i in range(k)]
            assert spans[0][0] == 0 and spans[-1][1] == n
            assert all(a[1] == b[0] for a, b in zip(spans, spans[1:]))
            assert all(hi > lo for lo, hi in spans)
    assert config.shard_span(None, 5) == (0, 5)


@pytest.mark.slow
def test_merge_refuses_folders_that_are_not_the_shards_of_one_cell(tmp_path):
    p = hrcsim("merge", f"out={tmp_path / 'm'}", str(tmp_path / "nothing"))
    assert p.returncode == 2 and "not a finished shard (no manifest)" in p.stderr
    p = hrcsim("merge", str(tmp_path))
    assert p.returncode == 2 and "out=DIR is needed" in p.stderr


@pytest.mark.slow
def test_shards_merge_into_exactly_the_whole_runs_folder(tmp_path):
    whole = tmp_path / "whole"
    p = hrcsim("run", *CELL, "batch_size=4", f"out={whole}")
    assert p.returncode == 0, p.stdout + p.stderr

    # the shards as one sweep over shard=i/k (one process), in batches of 2
    sweep_file = tmp_path / "shards.yaml"
    sweep_file.write_text("params:\n  shard: [" + ", ".join(f"'{i}/{K}'" for i in range(K)) + "]\n")
    shards = tmp_path / "shards"
    p = hrcsim("sweep", str(sweep_file), *CELL, "batch_size=2", f"out={shards}")
    assert p.returncode == 0, p.stdout + p.stderr
    dirs = sorted(d for d in shards.iterdir() if (d / "manifest.json").exists())
    assert len(dirs) == K
    sizes = sorted(len(pd.read_parquet(d / "episodes.parquet")) for d in dirs)
    assert sizes == [2, 2, 3]
    for d in dirs:
        m = json.loads((d / "manifest.json").read_text())
        lo, hi = m["shard"]["lo"], m["shard"]["hi"]
        ep = pd.read_parquet(d / "episodes.parquet")
        assert list(ep.episode) == list(range(lo, hi))  # the whole run's episodes, their own PRNG streams
        assert manifest.verify(d).ok

    merged = tmp_path / "merged"
    before = {d: (d / "episodes.parquet").read_bytes() for d in dirs}
    for out in (dirs[0], shards):  # out= one of the shards, or the folder that holds them: refused, nothing lost
        p = hrcsim("merge", f"out={out}", *map(str, dirs), "--force")
        assert p.returncode == 2 and "would replace the shards it reads" in p.stderr, p.stdout + p.stderr
        assert "Traceback" not in p.stderr
    assert {d: (d / "episodes.parquet").read_bytes() for d in dirs} == before and manifest.verify(dirs[0]).ok
    p = hrcsim("merge", f"out={merged}", *map(str, reversed(dirs)))  # any order
    assert p.returncode == 0, p.stdout + p.stderr
    for t in TABLES:
        assert (merged / t).read_bytes() == (whole / t).read_bytes(), f"{t} differs from the whole run's"
    mw = json.loads((whole / "manifest.json").read_text())
    mm = json.loads((merged / "manifest.json").read_text())
    assert mm["config_hash"] == mw["config_hash"] and mm["rows"] == N
    assert [s["shard"]["i"] for s in mm["merged_from"]] == list(range(K))
    assert manifest.verify(merged, mw["config_hash"]).ok

    # the merged folder is the whole cell: hrcsim run of the whole config skips it
    p = hrcsim("run", *CELL, f"out={merged}")
    assert p.returncode == 0 and "is complete (manifest verified), skipped" in p.stdout, p.stdout + p.stderr

    # a missing shard is named
    p = hrcsim("merge", f"out={tmp_path / 'part'}", str(dirs[0]), str(dirs[2]))
    assert p.returncode == 2 and f"shard(s) 1/{K} missing" in p.stderr, p.stderr
