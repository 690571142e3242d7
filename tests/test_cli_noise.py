"""No library noise in what a user reads: Warp's import prints, PyOpenGL's INFO line (hrcsim.app.noise)."""

from __future__ import annotations

import pytest

import subprocess
import sys

NOISE = ("Failed to import warp", "Failed to import mujoco_warp", "OpenGL_accelerate")


def hrcsim(*args):
    return subprocess.run([sys.executable, "-m", "hrcsim.cli", *args], capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_render_with_mjx_prints_no_library_noise_and_keeps_it_as_debug_records(tmp_path):
    # dynamics=mjx imports mujoco.mjx (whose warp module prints when Warp is missing) and the
    # renderer imports PyOpenGL (which logs at INFO through Hydra's job logging)
    plain = hrcsim("render", "dynamics=mjx", "render.max_frames=2", "render.gif=false", "solver.processes=1",
                   f"out={tmp_path / 'ep'}")
    assert plain.returncode == 0, plain.stdout + plain.stderr
    assert "rendered 2 frames" in plain.stdout
    for line in NOISE:
        assert line not in plain.stdout and line not in plain.stderr, (line, plain.stdout, plain.stderr)
    # hydra.verbose=true: each is one DEBUG record
    verbose = hrcsim("render", "dynamics=mjx", "render.max_frames=2", "render.gif=false",
                     "solver.processes=1", "hydra.verbose=true", f"out={tmp_path / 'ep2'}")
    assert verbose.returncode == 0, verbose.stdout + verbose.stderr
    lines = (verbose.stdout + verbose.stderr).splitlines()
    for line in NOISE:
        hits = [s for s in lines if line in s]
        assert hits and all("[DEBUG]" in s for s in hits), (line, hits)
