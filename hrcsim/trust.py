"""What an override may do without ``--trust``: set hrcsim's keys, never run code or write elsewhere.

Hydra reads overrides as more than values. ``hydra.callbacks.X._target_=builtins.open`` makes
Hydra import and call any function at start-up; a launcher's ``_target_``, a SLURM launcher's
``setup`` lines or Ray's ``runtime_env`` run commands; ``hydra.searchpath`` adds config folders
(and with them config files that do all of this); ``hydra.run.dir``, ``hydra.sweep.dir`` and
``hydra.output_subdir`` make Hydra write outside ``out=``; ``hydra.job.env_set`` sets variables
(``LD_PRELOAD``) that the CP-SAT worker processes inherit; an interpolation (``${oc.env:...}``)
copies the environment into the recorded config. A sweep file is data that people share, so
none of this may come from it, nor from a command line, unless the user says ``--trust``.

Allowed without it: every key of hrcsim's own schema (checked by ``hrcsim.validate``), a
choice of an installed Hydra config group (``hydra/launcher=local``), ``hydra.verbose``, and
the launcher settings in ``LAUNCHER_KEYS`` with plain values. Everything else under ``hydra``,
every ``_target_``-like key, and every ``${...}`` value is refused, naming the override, where
it came from, and the way out.
"""

from __future__ import annotations

from hrcsim.errors import UserError

TRUST_FLAG = "--trust"
# Keys Hydra's instantiate reads as code: never a value of hrcsim's schema.
INSTANTIATE_KEYS = ("_target_", "_args_", "_partial_", "_recursive_", "_convert_")
# Settings of the packaged launchers (conf/hydra/launcher/) that say how much runs where, nothing more.
LAUNCHER_KEYS = frozenset({
    # joblib (hydra/launcher=local)
    "n_jobs", "prefer", "backend", "verbose", "batch_size", "pre_dispatch", "timeout",
    # submitit (hydra/launcher=slurm, submitit_local)
    "timeout_min", "nodes", "tasks_per_node", "cpus_per_task", "gpus_per_node", "mem_gb", "partition",
    "array_parallelism", "qos", "account", "constraint", "comment", "name", "max_num_timeout",
    # ray (hydra/launcher=ray_cluster)
    "ray.init.address", "ray.init.num_cpus", "ray.init.num_gpus", "ray.remote.num_cpus",
    "ray.remote.num_gpus", "ray.remote.max_calls", "ray.remote.memory",
})
HYDRA_KEYS = frozenset({"hydra.verbose"})  # hydra.* values allowed besides the launcher's
# Hydra's options that read configs from elsewhere (--experimental-rerun unpickles a file).
REFUSED_OPTIONS = ("--config-dir", "-cd", "--config-path", "-cp", "--config-name", "-cn", "--experimental-rerun")


# One override of each kind that needs --trust (the reference page docs/inputs.md lists them with why).
EXAMPLES = (
    "+hydra.callbacks.x._target_=builtins.open", "hydra.launcher._target_=os.system",
    "+hydra.launcher.setup=[touch /tmp/x]", "+hydra.launcher.ray.init.runtime_env={pip:[pkg]}",
    "hydra.searchpath=[file:///tmp/conf]", "hydra.run.dir=/tmp/elsewhere", "hydra.sweep.dir=/tmp/elsewhere",
    "hydra.output_subdir=/tmp/x", "+hydra.job.env_set.LD_PRELOAD=/tmp/x.so", "hydra.job.chdir=true",
    "human.p_follow=${oc.env:HOME}", "+human._target_=builtins.exec",
)
# And of each kind allowed without it.
ALLOWED_EXAMPLES = ("human.p_error=0.4", "planner=nonadaptive_e0", "hydra/launcher=local", "hydra.launcher.n_jobs=2",
                    "hydra.launcher.ray.init.address=HOST:6379", "hydra.verbose=true", "seed=0,1")


class UntrustedError(UserError):
    """An override or option that would run code, read the environment or write outside ``out=``."""


def _key(override: str) -> str:
    o = str(override).strip()
    return o.lstrip("+~").split("=", 1)[0].strip()


def _value(override: str) -> str:
    return str(override).split("=", 1)[1] if "=" in str(override) else ""


def why_refused(override: str) -> str | None:
    """Why ``override`` needs ``--trust`` (one phrase), or ``None`` when it only sets a value."""
    key = _key(override)
    parts = key.replace("/", ".").split(".")
    if any(p in INSTANTIATE_KEYS for p in parts):
        return f"{parts[-1] if parts[-1] in INSTANTIATE_KEYS else 'an instantiate key'} makes Hydra import and run code"
    if "${" in _value(override):
        return "an interpolation (${...}) reads the environment or other keys into the recorded config"
    if parts[0] != "hydra":
        return None
    if key.startswith("hydra/"):  # a group choice: an installed config (no searchpath: see below)
        return None
    if key in HYDRA_KEYS:
        return None
    if key.startswith("hydra.launcher.") and key[len("hydra.launcher."):] in LAUNCHER_KEYS:
        return None
    if key.startswith("hydra.callbacks"):
        return "a Hydra callback imports and runs code"
    if key.startswith("hydra.searchpath"):
        return "a search path adds config folders from elsewhere"
    if key in ("hydra.run.dir", "hydra.sweep.dir", "hydra.sweep.subdir", "hydra.output_subdir") or key.startswith(
            ("hydra.run", "hydra.sweep", "hydra.runtime")):
        return "it makes Hydra write outside out= (give out=DIR instead)"
    if key.startswith("hydra.job.env_set") or key.startswith("hydra.job.env_copy"):
        return "it sets environment variables for the run and its worker processes"
    if key.startswith("hydra.launcher"):
        return f"only these launcher settings are plain values: {', '.join(sorted(LAUNCHER_KEYS))}"
    return "only hydra.verbose, hydra/GROUP=OPTION and plain launcher settings are allowed"


def refuse_untrusted(overrides, where: str) -> None:
    """Raise ``UntrustedError`` for the overrides from ``where`` that need ``--trust``."""
    bad = [(o, why_refused(o)) for o in overrides or ()]
    bad = [(o, w) for o, w in bad if w]
    if not bad:
        return
    lines = "\n".join(f"  {o}: {w}" for o, w in bad)
    raise UntrustedError(
        f"{where}: refused, nothing was run or written:\n{lines}\n"
        f"  Only a source you trust may do this: add {TRUST_FLAG} to the command (docs/study.md, \"Trust\")")


def refuse_options(args, command: str) -> None:
    """Raise ``UntrustedError`` for Hydra's options that read configs from elsewhere."""
    for a in args:
        opt = str(a).split("=", 1)[0]
        if opt in REFUSED_OPTIONS:
            raise UntrustedError(
                f"hrcsim {command}: {opt} is refused: hrcsim runs its own packaged configs, composed and "
                f"checked before anything runs; set keys with key=value (hrcsim {command} --help lists them)")
