"""Multi-device runs (issue 6): each batch split over the devices, records bit-identical to one device.

JAX fixes its device list when it starts, so the forced two-device CPU
(``XLA_FLAGS=--xla_force_host_platform_device_count=2``) runs in a subprocess.
"""

from __future__ import annotations

import pytest

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from conftest import compose_cfg
from hrcsim.run import population, simulate

REPO = Path(__file__).resolve().parents[2]
TABLES = ("episodes", "trajectories", "actions")
OVERRIDES = ["solver.processes=1", "human.p_follow=0.3", "human.p_error=0.4", "seed=7", "batch_size=4"]
N = 10  # 3 batches of 4 (2 padded rows), each split 2 + 2

CHILD = textwrap.dedent(
    """
    import json, sys
    import jax
    sys.path.insert(0, "tests")
    from conftest import compose_cfg
    from hrcsim.run import population, simulate
    from hrcsim import validate

    overrides, n, root = json.loads(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    out = {"device_count": jax.device_count(), "platform": jax.devices()[0].platform, "runs": {}}
    for devices in ("1", "all"):
        cfg = compose_cfg(*overrides, f"devices={devices}")
        cells = [population.cell_from_config(cfg.human, cfg.planner)]
        r = simulate.simulate(cfg, cells, n, stream=f"{root}/{devices}")
        out["runs"][devices] = r.sharding
    try:
        simulate.device_mesh(compose_cfg(*overrides, "devices=3"))
    except validate.ConfigError as exc:
        out["too_many"] = str(exc)
    print("RESULT " + json.dumps(out))
    """
)


@pytest.mark.slow
def test_two_forced_cpu_devices_shard_the_batch_and_give_identical_records(tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    p = subprocess.run([sys.executable, "-c", CHILD, json.dumps(OVERRIDES), str(N), str(tmp_path)],
                       cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    res = json.loads(p.stdout.split("RESULT ", 1)[1])
    assert res["device_count"] == 2 and res["platform"] == "cpu"
    one, two = res["runs"]["1"], res["runs"]["all"]
    assert one["devices"] == 1 and one["state_devices"] == 1 and one["state_shard_rows"] == 4
    # every leaf of the episode state lies on both devices, split along the episode axis
    assert two["devices"] == 2 and two["state_devices"] == 2 and two["state_shard_rows"] == 2
    assert two["batch"] == 4 and two["batches"] == 3 and two["padded"] == 2
    assert "devices='3'" in res["too_many"] and "1 to 2" in res["too_many"]

    # the same run in this process (one CPU device, no forced flag)
    cfg = compose_cfg(*OVERRIDES)
    r = simulate.simulate(cfg, [population.cell_from_config(cfg.human, cfg.planner)], N, stream=tmp_path / "here")
    assert r.sharding["devices"] == 1
    assert (r.episodes.status == "done").all() and len(r.episodes) == N
    for t in TABLES:
        here = (tmp_path / "here" / f"{t}.parquet").read_bytes()
        assert (tmp_path / "1" / f"{t}.parquet").read_bytes() == here, t
        assert (tmp_path / "all" / f"{t}.parquet").read_bytes() == here, t


def test_batch_is_rounded_up_to_the_device_count():
    assert simulate.batches(10, 4, 2) == (3, 4)
    assert simulate.batches(9, 4, 2) == (3, 4)  # 3 rows a batch, rounded up to 4
    assert simulate.batches(9, 4, 4) == (3, 4)
    assert simulate.batches(5, 4096, 8) == (1, 8)
