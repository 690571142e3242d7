"""Streamed run output (issue 7): Parquet written batch by batch, atomically, identical across batchings."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from conftest import compose_cfg
from hrcsim.run import population, results, simulate

REPO = Path(__file__).resolve().parents[2]


def _cli_with_sigint(*args) -> list[str]:
    """The ``hrcsim`` command with Python's SIGINT handler, even if started where SIGINT is ignored."""
    code = ("import runpy, signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "runpy.run_module('hrcsim.cli', run_name='__main__', alter_sys=True)")
    return [sys.executable, "-c", code, *args]
TABLES = ("episodes", "trajectories", "actions")


def _run(n, *overrides, stream=None):
    cfg = compose_cfg("solver.processes=1", *overrides)
    cells = [population.cell_from_config(cfg.human, cfg.planner)]
    return simulate.simulate(cfg, cells, n, stream=stream)


@pytest.mark.parametrize(
    "total, batch_size, multiple, expected",
    [
        (10, 4, 1, (3, 4)),  # was 4+4+4 with 2 padded rows; 4+4+2 pads 2: sizes ceil(10/3)=4
        (4097, 4096, 1, (2, 2049)),  # was 4096 + 4096 (4095 padded rows); now 1 padded row
        (12, 5, 1, (3, 4)),
        (12, 12, 1, (1, 12)),
        (1, 4096, 1, (1, 1)),
        (7, 4, 2, (2, 4)),
        (10, 3, 2, (3, 4)),  # ceil(10/4)=4 size 3 -> 4 (even), 3 batches suffice
        (1, 1, 2, (1, 2)),
    ],
)
def test_batches_are_equal_and_padding_is_small(total, batch_size, multiple, expected):
    n, size = simulate.batches(total, batch_size, multiple)
    assert (n, size) == expected
    assert size % multiple == 0
    assert n * size >= total and n * size - total < n * multiple  # less than a row (a device row) per batch
    assert size <= max(batch_size, multiple) + multiple - 1


@pytest.mark.slow
def test_streamed_files_equal_in_memory_tables_and_repeat_across_batch_sizes(tmp_path):
    runs = {}
    for name, extra in (("a", ("batch_size=4",)), ("b", ("batch_size=4",)), ("c", ("batch_size=7",)),
                        ("d", ("batch_size=4", "solver.processes=2", "solver.min_batch_for_pool=1"))):
        out = tmp_path / name
        runs[name] = _run(10, "human.p_follow=0.3", "human.p_error=0.8", "seed=5", *extra, stream=out)
        assert sorted(p.name for p in out.iterdir()) == sorted(f"{t}.parquet" for t in TABLES)  # no temp left
    mem = _run(10, "human.p_follow=0.3", "human.p_error=0.8", "seed=5", "batch_size=4")
    a = runs["a"]
    assert a.files == {t: tmp_path / "a" / f"{t}.parquet" for t in TABLES}
    # The streamed tables are the in-memory ones, read back from disk on access.
    assert a.episodes.equals(mem.episodes)
    assert a.trajectories.equals(mem.trajectories) and len(a.trajectories) > 10
    assert a.actions.equals(mem.actions) and len(a.actions) > 100
    assert pd.read_parquet(a.files["episodes"]).equals(mem.episodes)
    raw = {k: {t: r.files[t].read_bytes() for t in TABLES} for k, r in runs.items()}
    for t in TABLES:  # re-run and worker processes: the same bytes
        assert raw["a"][t] == raw["b"][t] == raw["d"][t], t
    for t in ("trajectories", "actions"):  # another batch size: the same bytes
        assert raw["a"][t] == raw["c"][t], t
    cols = [c for c in a.episodes.columns if c != "cache_hits"]  # which decisions hit the cache depends on batching
    assert a.episodes[cols].equals(runs["c"].episodes[cols])


def test_stream_row_groups_do_not_depend_on_the_pieces(tmp_path):
    df = pd.DataFrame({"row": range(1000), "x": [i * 0.5 for i in range(1000)], "s": ["ab"] * 1000})
    blobs = []
    for k, pieces in enumerate(([1000], [1, 299, 0, 700], [333, 333, 334])):
        with results.ParquetStream(tmp_path / f"{k}.parquet", row_group_rows=128) as s:
            at = 0
            for m in pieces:
                s.write(df.iloc[at:at + m])
                at += m
            p = s.commit()
        md = pq.read_metadata(p)
        assert md.num_rows == 1000 and md.num_row_groups == 8
        assert [md.row_group(i).num_rows for i in range(8)] == [128] * 7 + [104]
        assert pd.read_parquet(p).equals(df)
        blobs.append(p.read_bytes())
    assert blobs[0] == blobs[1] == blobs[2]


def test_stream_leaves_no_file_when_the_run_fails(tmp_path):
    final = tmp_path / "t.parquet"
    final.write_bytes(b"old complete file")
    with pytest.raises(RuntimeError, match="boom"):
        with results.ParquetStream(final, row_group_rows=4) as s:
            s.write(pd.DataFrame({"x": range(10)}))  # two row groups already on disk
            assert s.tmp.exists()
            raise RuntimeError("boom")
    assert final.read_bytes() == b"old complete file"
    assert list(tmp_path.iterdir()) == [final]


def test_interrupted_simulate_leaves_no_final_file(tmp_path):
    """A fault in the second batch (injected in the episode table): no final file, no temp file."""
    cfg = compose_cfg("solver.processes=1", "batch_size=2")
    cells = [population.cell_from_config(cfg.human, cfg.planner)]
    good = population.episodes(cells, 4)

    # cell index 5 does not exist: the second batch's parameters cannot be built
    bad = population.EpisodeTable(cell=good.cell.copy(), index=good.index, cells=good.cells)
    bad.cell[3] = 5
    out = tmp_path / "cell"
    with pytest.raises(IndexError):
        simulate.simulate(cfg, cells, table=bad, stream=out)
    assert list(out.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_sigint_or_sigterm_to_a_run_leaves_no_partial_parquet(tmp_path, sig, code, word):
    """Ctrl-C (to the process group) and SIGTERM (to the process, as ``kill`` or a scheduler sends it)."""
    out = tmp_path / "cell"
    args = _cli_with_sigint("run", "n_humans=40", "batch_size=4", f"out={out}", "solver.processes=1",
                            "dynamics=event")
    proc = subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        t0 = time.time()
        # Wait until the streamed temp files hold a batch: the interrupt lands mid-run.
        while not list(out.glob(".episodes.parquet.tmp-*")):
            assert proc.poll() is None, proc.communicate()
            assert time.time() - t0 < 300
            time.sleep(0.05)
        if sig == signal.SIGINT:
            os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C does: the whole process group
        else:
            proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == code, (proc.returncode, stderr)
    assert word in stderr and "Traceback" not in stderr, stderr
    # No final Parquet, no temp file, no manifest: only the folder's lock and Hydra's job log.
    assert sorted(p.name for p in out.iterdir() if p.name not in (".hrcsim-lock", ".hrcsim-lock.json")) in ([], ["cli.log"])
