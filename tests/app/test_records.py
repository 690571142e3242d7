"""What a cell records is the config it ran: a key changed through any entry (run, sweep, study, a scenario
preset) is in its manifest, changes its hash, and is named in the report's options block."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hrcsim.run import manifest

FAST = ["n_humans=2", "dynamics=event", "solver.processes=1", "quiet=true"]
# One key of each wing the issue names: the planner, the estimator and the scenario.
CHANGED = ["planner.cf_factor=3", "estimator.window=5", "scenario.human_stock=12"]


def hrcsim(*args, cwd):
    return subprocess.run([sys.executable, "-m", "hrcsim.cli", *args], capture_output=True, text=True, timeout=600,
                          cwd=cwd)


def _entry(kind: str, tmp_path):
    """The folder of cell pf0.3_pe0.1 (adaptive) written through ``kind``, with CHANGED over sim2022."""
    keys = ["scenario=sim2022", *CHANGED]
    if kind == "run":
        out = tmp_path / "run" / "pf0.3_pe0.1_adaptive"
        p = hrcsim("run", "human.p_follow=0.3", "human.p_error=0.1", *keys, *FAST, f"out={out}", cwd=tmp_path)
    elif kind == "sweep":
        f = tmp_path / "s.yaml"
        f.write_text("overrides:\n  scenario: sim2022\n  planner.cf_factor: 3\n  estimator.window: 5\n"
                     "  scenario.human_stock: 12\nparams:\n  human.p_follow: [0.3]\n  human.p_error: [0.1]\n")
        out = tmp_path / "sweep" / "pf0.3_pe0.1_adaptive"
        p = hrcsim("sweep", str(f), *FAST, f"out={out.parent}", cwd=tmp_path)
    else:
        out = tmp_path / "study" / "pf0.3_pe0.1_adaptive"
        p = hrcsim("study", "study.p_follow=[0.3]", "study.p_error=[0.1]", "study.planners=[adaptive]", *keys, *FAST,
                   f"out={out.parent}", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    return out


@pytest.mark.parametrize("kind", ["run", "sweep", "study"])
@pytest.mark.slow
def test_a_changed_key_is_recorded_hashed_and_disclosed(tmp_path, kind):
    out = _entry(kind, tmp_path)
    m = json.loads((out / "manifest.json").read_text())
    cfg = m["config"]
    assert (cfg["planner"]["cf_factor"], cfg["estimator"]["window"], cfg["scenario"]["human_stock"]) == (3, 5, 12)
    assert cfg["planner"]["robot_switch"] == "tr_pf" and cfg["estimator"]["grid_f"] == 6  # sim2022's preset
    for key in CHANGED:  # each key moves the hash: what is hashed is what ran
        section, rest = key.split(".", 1)
        name = rest.split("=")[0]
        other = json.loads(json.dumps(cfg))
        other[section][name] = cfg[section][name] + 1
        assert manifest.config_hash(other) != m["config_hash"], key
    assert manifest.config_hash(cfg) == m["config_hash"]
    p = hrcsim("report", str(out.parent), "--no-figures", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    block = (out.parent / "findings.md").read_text().split("options that differ from the world's defaults: ")[1]
    block = block.split("\n")[0]
    for key in CHANGED:
        assert f"`{key}`" in block, (key, block)
    assert "robot_switch" not in block  # the world's own default is not an option
