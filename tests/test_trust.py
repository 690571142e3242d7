"""No code, no environment and no writes outside out= from an override, unless --trust is given.

Every mechanism Hydra offers for it is tried: a callback's and a launcher's ``_target_``, a
launcher's shell ``setup``, ``hydra.searchpath``, the run and sweep folders, ``env_set``, and
interpolation resolvers; through the command line, a sweep file's ``overrides``, ``params`` and
``grids``, and Hydra's options that read configs from elsewhere.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from hrcsim import trust
from hrcsim.paper import sweep

REFUSED = [
    "+hydra.callbacks.x._target_=builtins.open",
    "hydra.callbacks.output._target_=shutil.copyfile",
    "hydra.launcher._target_=os.system",
    "+hydra.launcher.setup=[touch /tmp/x]",
    "+hydra.launcher.ray.init.runtime_env={pip:[evil]}",
    "hydra.searchpath=[file:///tmp/evil]",
    "hydra.run.dir=/tmp/elsewhere",
    "hydra.sweep.dir=/tmp/elsewhere",
    "hydra.sweep.subdir=../../x",
    "hydra.output_subdir=/tmp/x",
    "+hydra.job.env_set.LD_PRELOAD=/tmp/evil.so",
    "hydra.job.chdir=true",
    "human.p_follow=${oc.env:HOME}",
    "seed=${now:%s}",
    "+human._target_=builtins.exec",
]
ALLOWED = ["human.p_error=0.4", "planner=nonadaptive_e0", "hydra/launcher=local", "hydra.launcher.n_jobs=2",
           "hydra.launcher.ray.init.address=localhost:6379", "hydra.verbose=true", "seed=0,1", "~seed"]


@pytest.mark.parametrize("override", REFUSED)
def test_an_override_that_runs_code_or_writes_elsewhere_needs_trust(override):
    assert trust.why_refused(override)
    with pytest.raises(trust.UntrustedError, match=r"--trust"):
        trust.refuse_untrusted(["n_humans=2", override], "the command line")


@pytest.mark.parametrize("override", ALLOWED)
def test_values_group_choices_and_plain_launcher_settings_are_allowed(override):
    assert trust.why_refused(override) is None
    trust.refuse_untrusted([override], "the command line")


def _file(tmp_path, text: str):
    p = tmp_path / "shared.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("section", [
    "overrides:\n  +hydra.callbacks.x._target_: shutil.copyfile\nparams:\n  human.p_error: [0.1]\n",
    "overrides:\n  - hydra.searchpath=[file:///tmp]\nparams:\n  human.p_error: [0.1]\n",
    "params:\n  human.p_error: [0.1]\n  +hydra.callbacks.x._target_: [builtins.open]\n",
    "params:\n  human.p_error: [0.1]\ngrids:\n  - {hydra.run.dir: [/tmp/elsewhere]}\n",
    "params:\n  human.p_error: [0.1]\ngrids:\n  - {human.p_follow: '${oc.env:HOME}'}\n",
])
def test_a_sweep_file_cannot_run_code_or_write_elsewhere(tmp_path, section):
    with pytest.raises(trust.UntrustedError, match="sweep file"):
        sweep.load_spec(_file(tmp_path, section))
    assert sweep.load_spec(_file(tmp_path, section), trusted=True).grids  # --trust lets it through


@pytest.mark.parametrize("key", ["out", "overwrite"])
def test_a_sweep_file_cannot_choose_its_folder_or_replace_results(tmp_path, key):
    text = f"overrides:\n  {key}: /tmp/elsewhere\nparams:\n  human.p_error: [0.1]\n"
    for trusted in (False, True):
        with pytest.raises(sweep.SweepError, match=rf"{key} cannot be set in a sweep file"):
            sweep.load_spec(_file(tmp_path, text), trusted=trusted)


def test_a_key_in_params_and_in_a_grid_is_refused_not_dropped(tmp_path):
    text = "params:\n  human.p_error: [0.1]\ngrids:\n  - {human.p_error: [0.4], human.p_follow: [0.3]}\n"
    with pytest.raises(sweep.SweepError, match=r"grids\[0\] and params both set human.p_error"):
        sweep.load_spec(_file(tmp_path, text))


def hrcsim(*args, cwd):
    return subprocess.run([sys.executable, "-m", "hrcsim.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600)


@pytest.mark.slow
def test_a_callback_on_the_command_line_runs_only_with_trust(tmp_path):
    """``builtins.open(victim, 'w')`` as a callback: refused (the file kept), and run with --trust."""
    victim = tmp_path / "victim.txt"
    victim.write_text("kept\n")
    cell = ["n_humans=1", "dynamics=event", "quiet=true", "solver.processes=1", f"out={tmp_path / 'o'}"]
    attack = ["+hydra.callbacks.x._target_=builtins.open", f"+hydra.callbacks.x.file={victim}",
              "+hydra.callbacks.x.mode=w"]
    for command in ("run", "render", "study"):
        p = hrcsim(command, *cell, *attack, cwd=tmp_path)
        assert p.returncode == 2 and "--trust" in p.stderr and "Traceback" not in p.stderr, p.stderr
        assert victim.read_text() == "kept\n"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["victim.txt"]  # nothing written
    p = hrcsim("run", "--trust", *cell, *attack, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert victim.read_text() == ""  # the switch is what stood in the way


@pytest.mark.slow
def test_a_sweep_file_that_copies_itself_into_a_pth_file_is_refused(tmp_path):
    """The shared-file attack: a callback that copies the file into site-packages' startup hooks."""
    evil = tmp_path / "evil.pth"
    f = _file(tmp_path, "overrides:\n  +hydra.callbacks.x._target_: shutil.copyfile\n"
                        f"  +hydra.callbacks.x.src: {tmp_path / 'shared.yaml'}\n  +hydra.callbacks.x.dst: {evil}\n"
                        "params:\n  human.p_error: [0.1]\n")
    p = hrcsim("sweep", str(f), "n_humans=1", "dynamics=event", f"out={tmp_path / 'out'}", cwd=tmp_path)
    assert p.returncode == 2 and f"sweep file {f}" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert not evil.exists() and not (tmp_path / "out").exists()


@pytest.mark.parametrize("option", [["--config-dir", "/tmp"], ["--config-dir=/tmp"], ["-cd", "/tmp"],
                                    ["--config-path", "/tmp"], ["--config-name", "x"],
                                    ["--experimental-rerun", "/tmp/config.pickle"]])
def test_options_that_read_configs_from_elsewhere_are_refused(tmp_path, option):
    p = hrcsim("run", *option, "n_humans=1", "dynamics=event", cwd=tmp_path)
    assert p.returncode == 2 and f"{option[0].split('=')[0]} is refused" in p.stderr, p.stderr
    assert not any(tmp_path.iterdir())


def test_the_documented_examples_are_what_the_rules_do():
    """docs/inputs.md lists trust.EXAMPLES as refused and trust.ALLOWED_EXAMPLES as accepted."""
    assert all(trust.why_refused(o) for o in trust.EXAMPLES)
    assert not any(trust.why_refused(o) for o in trust.ALLOWED_EXAMPLES)
