"""A plain (non-editable) ``pip install`` of hrcsim works on its own: every module imports, and
``hrcsim run`` and ``hrcsim sweep`` find their configs inside the installed package, from a
folder that is not the repository."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _sh(args, cwd, timeout=600):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HRCSIM_CONF")}
    p = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"{' '.join(map(str, args))}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A fresh venv holding a wheel of hrcsim; its dependencies come from this environment."""
    root = tmp_path_factory.mktemp("install")
    src = root / "src"  # a copy, so that the build leaves nothing in the repository
    shutil.copytree(REPO / "hrcsim", src / "hrcsim", ignore=shutil.ignore_patterns("__pycache__"))
    for f in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / f, src / f)
    wheels = root / "wheels"
    _sh([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "--no-build-isolation", "-q",
         "-w", str(wheels)], cwd=root)
    env_dir = root / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(_sh([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=root).strip())
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")  # jax, mujoco, ... as installed here
    _sh([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", *map(str, wheels.glob("*.whl"))], cwd=root)
    work = root / "work"
    work.mkdir()
    return env_dir, work


@pytest.mark.slow
def test_every_module_imports_from_the_installed_package(installed):
    env_dir, work = installed
    code = (
        "import importlib, pkgutil, hrcsim\n"
        "names = [m.name for m in pkgutil.walk_packages(hrcsim.__path__, 'hrcsim.')]\n"
        "for n in names: importlib.import_module(n)\n"
        "print(hrcsim.__file__); print(len(names))\n"
    )
    out = _sh([str(env_dir / "bin" / "python"), "-c", code], cwd=work).split()
    assert Path(out[-2]).is_relative_to(env_dir), out  # the installed copy, not the repository
    assert int(out[-1]) >= 40


@pytest.mark.slow
def test_run_and_sweep_work_from_the_installed_package(installed):
    env_dir, work = installed
    hrcsim = str(env_dir / "bin" / "hrcsim")
    out = _sh([hrcsim, "run", "n_humans=2", "dynamics=event", "out=cell"], cwd=work)
    assert (work / "cell" / "episodes.parquet").exists() and "n_human_errors" in out
    (work / "tiny.yaml").write_text("description: two cells\nparams:\n  human.p_error: [0.1, 0.8]\n")
    out = _sh([hrcsim, "sweep", "tiny.yaml", "n_humans=2", "dynamics=event", "quiet=true", "out=sw"], cwd=work)
    assert "finished" in out
    assert len(list((work / "sw").glob("*/manifest.json"))) == 2
