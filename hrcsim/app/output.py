"""Where a command writes: its output folder checked, locked and guarded before any work.

The rules (docs/study.md, "Output folders"), for ``hrcsim run``, ``study``, ``render``,
``replay`` and ``sweep``:

* **Writable, checked first.** The folder is made and a probe file is written and removed
  before any work; a folder that cannot be made or written to (an existing file, a path
  under a file such as ``/dev/null/x``, a read-only place) is refused naming the key and the
  path (``UserError``: one line, exit 2).
* **One writer at a time.** The folder is locked (``filelock``, the lock file ``.hrcsim-lock``)
  for the whole command; the holder writes its pid, host, command and start time into the
  side file ``.hrcsim-lock.json``. A second command on the same folder is refused at once,
  naming the holder. A sweep locks its sweep folder and each cell its own cell folder, so the
  cells a sweep runs never wait on the sweep's lock; a folder inside one that another command
  holds is refused too (a run into a cell that a running sweep has not reached yet), except for
  that sweep's own jobs (``HRCSIM_SWEEP_FOLDER``, set for them through Hydra's ``env_set``).
* **Nothing replaced silently.** A folder that holds the finished results of another config
  (a cell's ``manifest.json``, or ``hrcsim-output.json``, the record ``study``, ``render`` and
  ``replay`` write last) is refused, saying what differs and which files would be replaced,
  unless ``overwrite=true`` (or ``--force``). The same config is not a conflict (``hrcsim run``
  skips a cell whose manifest verifies, and recomputes one whose files or code changed); nor
  is a folder without such a record (an unfinished run): its files are replaced, and the
  command says so.
* **Hydra writes only there.** ``HydraOutput``, a Hydra callback (``hydra.callbacks`` in
  ``conf/config.yaml``), runs the first two checks before Hydra makes its run folder: with
  ``out=`` given, Hydra's run (or multirun) folder is ``out=`` itself and its ``.hydra`` copy
  of the config is not written (the manifest or record holds the config); a refused command
  leaves Hydra a temporary folder, removed at exit, so it writes nothing anywhere.

Locks are re-entrant within a process (the callback and the task share one), and released
when the command ends (at exit at the latest; a killed process's lock is released by the OS).
"""

from __future__ import annotations

import atexit
import hashlib
import json
import os
import shlex
import shutil
import socket
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from hrcsim.errors import UserError
from hrcsim.run import manifest

LOCK_NAME = ".hrcsim-lock"  # the lock file (flock); left in place, it is never a result
HOLDER_NAME = ".hrcsim-lock.json"  # the lock's side file: who holds it
RECORD_NAME = "hrcsim-output.json"  # written last by study / render / replay: a finished output of a config
RECORD_FORMAT = "hrcsim-output/1"
PROBE_PREFIX = ".hrcsim-probe-"
OWN_FILES = (LOCK_NAME, HOLDER_NAME)
# Set (through hydra.job.env_set) in the jobs of a multirun whose folder was refused at start:
# ``KEY=FOLDER``; each job refuses too, without writing.
REFUSED_ENV = "HRCSIM_OUTPUT_REFUSED"
# Set (through hydra.job.env_set) in the jobs of a sweep: the sweep folder its process holds, inside which
# the job may lock its cell's folder.
SWEEP_ENV = "HRCSIM_SWEEP_FOLDER"
RECORD_DROP = ("overwrite",)  # keys of a replay's arguments that do not change what it writes
OWN_SECTIONS = {"render": ("render",), "study": ("study",)}  # what only that command reads: in its record's hash
LIST_FILES = 6  # files named in a message before "and N more"
LIST_KEYS = 4  # config differences named in a message


class OutputError(UserError):
    """An output folder that cannot be used: not writable, in use, or holding other results."""


# --- writability -----------------------------------------------------------------------------


def _first_existing(p: Path) -> Path:
    for q in (p, *p.parents):
        try:
            os.stat(q)
            return q
        except OSError:
            continue
    return Path(p.anchor or "/")


def check_writable(folder, label: str) -> Path:
    """Make ``folder`` (with its parents) and write and remove a probe file in it; its resolved path.

    Raises ``OutputError`` naming ``label`` (``out=PATH``) and what is in the way.
    """
    p = Path(os.path.expanduser(str(folder)))
    if p.exists() and not p.is_dir():
        raise OutputError(f"{label}: is an existing file, not a folder; choose a folder (nothing was written)")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        base = _first_existing(p.parent)
        why = (f"{base} is a file, not a folder" if base.exists() and not base.is_dir()
               else f"{exc.strerror or exc} ({exc.filename or p})")
        raise OutputError(f"{label}: cannot create the folder: {why}; nothing was written") from None
    probe = p / f"{PROBE_PREFIX}{os.getpid()}"
    try:
        with open(probe, "wb") as f:
            f.write(b"hrcsim write probe\n")
    except OSError as exc:
        raise OutputError(f"{label}: cannot write in the folder {p}: {exc.strerror or exc}; nothing was written") from None
    finally:
        try:
            probe.unlink()
        except OSError:
            pass
    return p.resolve()


# --- the lock --------------------------------------------------------------------------------


@dataclass
class _Held:
    lock: object
    count: int = 1


_HELD: dict[Path, _Held] = {}


def command_line() -> str:
    """This process's command as the user typed it (``hrcsim run ...`` when it is hrcsim's CLI)."""
    argv = [str(a) for a in (getattr(sys, "orig_argv", None) or sys.argv)]
    for i, a in enumerate(argv):
        if a == "-m" and i + 1 < len(argv) and argv[i + 1] in ("hrcsim.cli", "hrcsim"):
            return shlex.join(["hrcsim", *argv[i + 2:]])
        if i > 0 and Path(a).name == "hrcsim":
            return shlex.join(["hrcsim", *argv[i + 1:]])
    return shlex.join(argv)


def _write_json(path: Path, d: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(json.dumps(d, indent=1, default=str) + "\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def holder(folder) -> dict | None:
    """What the lock's side file says about the process holding ``folder``'s lock."""
    try:
        d = json.loads((Path(folder) / HOLDER_NAME).read_text())
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) else None


def _busy(folder: Path, label: str) -> OutputError:
    h = None
    for _ in range(10):  # the holder writes its side file just after taking the lock
        h = holder(folder)
        if h is not None:
            break
        time.sleep(0.05)
    if h is None:
        who = f"another process (it has not written {folder / HOLDER_NAME} yet)"
    else:
        cmd = " ".join(str(h.get("command")).split())
        cmd = cmd if len(cmd) <= 200 else cmd[:197] + "..."
        who = f"another hrcsim: pid {h.get('pid')} on {h.get('host')}, started {h.get('started')}, running `{cmd}`"
    return OutputError(f"{label} is in use by {who}. Two commands must not write one folder: wait for it "
                       "to end, or choose another folder; nothing was written")


def _held_above(p: Path, label: str) -> None:
    """Refuse ``p`` when a folder above it is locked by another process (a sweep writing its cells), unless
    this process is a job of that sweep (``SWEEP_ENV``, set for the jobs through Hydra's ``env_set``)."""
    from filelock import FileLock, Timeout

    mine = os.environ.get(SWEEP_ENV)
    for a in p.parents:
        if not (a / LOCK_NAME).is_file() or a in _HELD or str(a) == mine:
            continue
        probe = FileLock(str(a / LOCK_NAME))
        try:
            probe.acquire(timeout=0)
        except Timeout:
            raise _busy(a, f"{label} lies in {a}, which") from None
        except OSError:
            continue
        probe.release()


def acquire(folder, label: str) -> Path:
    """Check ``folder`` is writable and take its lock (re-entrant in this process); its resolved path.

    A folder inside one that another command holds (a cell of a running sweep) is refused too."""
    from filelock import FileLock, Timeout

    p = check_writable(folder, label)
    if p not in _HELD:
        _held_above(p, label)
    held = _HELD.get(p)
    if held is not None:
        held.count += 1
        return p
    lock = FileLock(str(p / LOCK_NAME))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise _busy(p, label) from None
    except OSError as exc:
        raise OutputError(f"{label}: cannot lock the folder {p}: {exc.strerror or exc}") from None
    _HELD[p] = _Held(lock)
    try:
        _write_json(p / HOLDER_NAME, {
            "pid": os.getpid(), "host": socket.gethostname(), "command": command_line(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "cwd": os.getcwd(),
        })
    except OSError:
        pass  # the lock holds without it; a refused command then says the holder is unknown
    return p


def release(folder, *, all_holds: bool = False) -> None:
    """Drop one hold (or every hold) of ``folder``'s lock; the last one removes the side file and unlocks."""
    p = Path(folder).resolve()
    held = _HELD.get(p)
    if held is None:
        return
    held.count = 0 if all_holds else held.count - 1
    if held.count > 0:
        return
    del _HELD[p]
    try:
        (p / HOLDER_NAME).unlink(missing_ok=True)
    except OSError:
        pass
    try:
        held.lock.release(force=True)
    except Exception:  # the process is ending or the folder is gone: the OS drops the lock anyway
        pass


def held(folder) -> bool:
    return Path(folder).resolve() in _HELD


@atexit.register
def _release_all() -> None:
    for p in list(_HELD):
        release(p, all_holds=True)


# --- what a folder already holds -------------------------------------------------------------


@dataclass
class Existing:
    """The finished output a folder holds: of which command and config, in which files."""

    command: str
    config_hash: str | None
    config: dict
    files: list[str]
    source: str  # the file that says so: manifest.json or hrcsim-output.json
    created: str | None = None


def load_record(folder) -> dict | None:
    try:
        d = json.loads((Path(folder) / RECORD_NAME).read_text())
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) and d.get("format") == RECORD_FORMAT else None


def existing(folder) -> Existing | None:
    """The finished output in ``folder`` (a cell's manifest, else a record), or ``None``."""
    m = manifest.load(folder)
    if m is not None:
        return Existing("run", m.get("config_hash"), m.get("config") or {}, [manifest.NAME, *(m.get("files") or {})],
                        manifest.NAME, m.get("created"))
    r = load_record(folder)
    if r is not None:
        return Existing(str(r.get("command")), r.get("config_hash"), r.get("config") or {},
                        [RECORD_NAME, *(r.get("files") or {})], RECORD_NAME, r.get("created"))
    return None


def _hydra_log() -> str | None:
    """The name of the log file Hydra's job writes into its folder (``cli.log``), when in a Hydra job."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return f"{HydraConfig.get().job.name}.log" if HydraConfig.initialized() else None
    except Exception:  # no Hydra, or no job name: nothing to leave out
        return None


def present_files(folder) -> list[str]:
    """The files and folders at the top of ``folder`` (hidden ones, the lock and Hydra's job log
    left out), sorted."""
    try:
        entries = sorted(os.scandir(folder), key=lambda e: e.name)
    except OSError:
        return []
    log = _hydra_log()
    return [e.name + ("/" if e.is_dir() else "") for e in entries if not e.name.startswith(".") and e.name != log]


def _names(files: list[str]) -> str:
    shown = ", ".join(files[:LIST_FILES])
    return shown + (f" and {len(files) - LIST_FILES} more" if len(files) > LIST_FILES else "")


def _flat(d, prefix: str = "") -> dict:
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: d}


def config_diff(old: dict, new: dict, limit: int = LIST_KEYS) -> str:
    """The keys whose values differ, ``key: old -> new``, at most ``limit`` of them."""
    fo, fn = _flat(old), _flat(new)
    missing = object()
    keys = sorted(k for k in fo.keys() | fn.keys() if fo.get(k, missing) != fn.get(k, missing))
    if not keys:
        return "the same keys and values"
    parts = [f"{k}: {json.dumps(fo.get(k), default=str) if k in fo else '(none)'} -> "
             f"{json.dumps(fn.get(k), default=str) if k in fn else '(none)'}" for k in keys[:limit]]
    return ", ".join(parts) + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


def config_hash(command: str, cfg_dict: dict) -> str:
    """The hash a command's output is recorded under: a cell's ``manifest.config_hash``; for
    ``render`` and ``study`` their own sections count too (they say what it makes)."""
    if command == "replay":
        d = {k: v for k, v in cfg_dict.items() if k not in RECORD_DROP and k != "out"}
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()
    return manifest.config_hash(cfg_dict, keep=OWN_SECTIONS.get(command, ()))


def _compared(command: str, cfg_dict: dict) -> dict:
    if command == "replay":
        return {k: v for k, v in cfg_dict.items() if k not in RECORD_DROP and k != "out"}
    return manifest.hashed_config(cfg_dict, keep=OWN_SECTIONS.get(command, ()))


def write_record(folder, command: str, cfg_dict: dict, files) -> Path:
    """Write ``hrcsim-output.json``, last: ``folder`` holds the finished output of this command and config."""
    p = Path(folder)
    recs = {}
    for f in files:
        f = Path(f)
        f = f if f.is_absolute() else p / f
        if f.is_file():
            recs[f.resolve().relative_to(p.resolve()).as_posix()] = {"bytes": f.stat().st_size}
    rec = {
        "format": RECORD_FORMAT, "command": command, "config_hash": config_hash(command, cfg_dict),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "host": socket.gethostname(),
        "command_line": command_line(), "files": recs, "config": cfg_dict,
    }
    _write_json(p / RECORD_NAME, rec)
    return p / RECORD_NAME


def conflict(folder, command: str, cfg_dict: dict, new_hash: str | None = None) -> Existing | None:
    """The finished output of another command or config in ``folder``, or ``None``."""
    ex = existing(folder)
    if ex is None:
        return None
    new_hash = new_hash or config_hash(command, cfg_dict)
    if ex.command == command and ex.config_hash == new_hash:
        return None
    return ex


def _describe(ex: Existing, command: str, cfg_dict: dict) -> str:
    other = "another config" if ex.command == command else f"another command, hrcsim {ex.command}"
    when = f" of {ex.created}" if ex.created else ""
    diff = config_diff(_compared(ex.command, ex.config), _compared(command, cfg_dict))
    return f"the results of {other} ({ex.source}{when}; config {diff})"


def conflict_text(label: str, ex: Existing, command: str, cfg_dict: dict) -> str:
    return f"{label} holds {_describe(ex, command, cfg_dict)}"


def refuse_other_cells(root: Path, cells, total: int, label: str) -> None:
    """Refuse (``OutputError``) when any of the cell folders ``root/name`` of ``cells``, ``(name, config
    dict, config hash)`` each, holds the results of another config: before a sweep or a study writes them."""
    clash = []
    for name, cfg_dict, h in cells:
        ex = conflict(root / name, "run", cfg_dict, h)
        if ex is not None:
            clash.append((name, cfg_dict, ex))
    if not clash:
        return
    lines = [f"  {name}: {conflict_text('', ex, 'run', cfg).strip()}" for name, cfg, ex in clash[:3]]
    if len(clash) > 3:
        lines.append(f"  and {len(clash) - 3} more")
    files = sorted({f for _, _, ex in clash for f in ex.files})
    raise OutputError(
        f"{label}: {len(clash)} of {total} cell folders hold the results of another config:\n"
        + "\n".join(lines)
        + f"\n  Running would replace their files ({', '.join(files)}).\n  Add overwrite=true (or --force) to "
        "replace them, or choose another out=; nothing was written"
    )


# --- a command's claim on its folder ---------------------------------------------------------


@dataclass
class Claim:
    """A folder locked for one command; what it held before (``replacing``, ``partial``)."""

    folder: Path
    label: str
    command: str
    replacing: Existing | None = None  # another config's results, replaced (overwrite=true)
    partial: list[str] = field(default_factory=list)  # files with no record of a finished run
    _cfg: dict = field(default_factory=dict)

    def note(self) -> str | None:
        """One line on what this command replaces, or ``None`` when the folder held nothing."""
        if self.replacing is not None:
            return (f"overwrite=true: replacing {_describe(self.replacing, self.command, self._cfg)} in "
                    f"{self.label}; removed {_names(self.replacing.files)}")
        if self.partial:
            return (f"{self.label} holds files but no record of a finished run (an unfinished or older run: "
                    f"{_names(self.partial)}); they are replaced where this run writes the same names")
        return None

    def remove_replaced(self) -> None:
        """Delete the files the replaced results listed (inside the folder only)."""
        if self.replacing is None:
            return
        root = self.folder.resolve()
        for rel in self.replacing.files:
            f = (root / rel).resolve()
            if root in f.parents and f.is_file():
                f.unlink(missing_ok=True)

    def __enter__(self) -> "Claim":
        return self

    def __exit__(self, *exc) -> None:
        release(self.folder)


def claim(folder, label: str, command: str, cfg_dict: dict | None = None, *, overwrite: bool = False,
          new_hash: str | None = None, check_results: bool = True) -> Claim:
    """Check, lock and guard ``folder`` for ``command`` (use as ``with claim(...) as c:``).

    Refuses (``OutputError``) a folder that is not writable, is locked by another process, or
    holds the finished results of another command or config (unless ``overwrite``).
    """
    p = acquire(folder, label)
    c = Claim(p, label, command, _cfg=cfg_dict or {})
    try:
        if check_results and cfg_dict is not None:
            ex = conflict(p, command, cfg_dict, new_hash)
            if ex is not None and not overwrite:
                raise OutputError(
                    conflict_text(label, ex, command, cfg_dict)
                    + f".\n  Running would replace {_names(ex.files)} in {p}.\n  Add overwrite=true (or --force) "
                    "to replace them, or choose another folder; nothing was written"
                )
            c.replacing = ex
            if ex is None and existing(p) is None:
                c.partial = present_files(p)
    except BaseException:
        release(p)
        raise
    return c


# --- Hydra: its run folder inside out=, and nothing written for a refused command ------------

_REFUSED: dict[str, UserError] = {}  # in this process: the error of the folder refused before Hydra wrote
_LAUNCHED = {"hydra": False}  # in this process: Hydra composed the config and started a run or multirun


def hydra_launched() -> bool:
    """Whether Hydra got as far as starting a run (its config composed): an exit 1 before that is
    Hydra refusing its own arguments (a user error), one after it an error of the run."""
    return _LAUNCHED["hydra"]


def raise_if_refused() -> None:
    """In a task: raise the error of the folder the callback refused before the run (nothing was written).

    A multirun's job in another process (a launcher's worker) finds it in ``$HRCSIM_OUTPUT_REFUSED``
    and checks the folder again for the message."""
    if "run" in _REFUSED:
        raise _REFUSED["run"]
    v = os.environ.get(REFUSED_ENV)
    if not v:
        return
    label, folder = v, (v.split("=", 1)[1] if "=" in v else v)
    release(acquire(folder, label))  # raises the folder's error; if it has gone since, the generic one:
    raise OutputError(f"{label}: refused when the multirun started; nothing was written")


def _user_set(config) -> set:
    from omegaconf import OmegaConf

    ov = OmegaConf.select(config, "hydra.overrides.hydra", default=None) or []
    return {str(o).split("=", 1)[0].lstrip("+~") for o in ov}


def _hydra_set(config, updates: dict, *, as_overrides: bool) -> None:
    """Set Hydra keys on ``config``; with ``as_overrides`` also as Hydra overrides, which the
    multirun's job configs are composed with."""
    from omegaconf import OmegaConf, open_dict, read_write

    from hrcsim.paper.sweep import hydra_value

    with read_write(config), open_dict(config):
        for k, v in updates.items():
            OmegaConf.update(config, k.lstrip("+"), v, merge=False, force_add=True)
            if as_overrides:
                config.hydra.overrides.hydra.append(f"{k}={hydra_value(v)}")


def _prevalidate(config) -> None:
    """The task's config check, before Hydra writes anything (the task repeats it and refuses)."""
    import copy

    from omegaconf import open_dict, read_write

    from hrcsim.app.configs import prepare

    task_cfg = copy.deepcopy(config)
    with read_write(task_cfg), open_dict(task_cfg):
        del task_cfg["hydra"]
    prepare(task_cfg)


class HydraOutput:
    """Hydra callback (``hydra.callbacks.output`` in conf/config.yaml): locks the output folder and
    points Hydra's run or multirun folder at it before Hydra writes anything.

    The folder is ``out=`` when given, else Hydra's ``hydra.run.dir`` / ``hydra.sweep.dir``. With
    ``out=`` given (and no ``hydra.run.dir`` / ``hydra.sweep.dir`` / ``hydra.output_subdir`` of the
    user's), Hydra's folder becomes ``out=`` and ``.hydra`` is not written. When the folder is
    refused, Hydra gets a temporary folder (removed at exit) and the task raises the error.
    Holds no lock itself (a launcher may pickle it): the locks are this module's.
    """

    def __init__(self, **_):
        self.folder: str | None = None

    def on_run_start(self, config, **kwargs) -> None:
        self._start(config, multirun=False)

    def on_multirun_start(self, config, **kwargs) -> None:
        self._start(config, multirun=True)

    def on_run_end(self, config, **kwargs) -> None:
        self._end()

    def on_multirun_end(self, config, **kwargs) -> None:
        self._end()

    def on_job_start(self, config, **kwargs) -> None:
        pass

    def on_job_end(self, config, **kwargs) -> None:
        pass

    def _end(self) -> None:
        if self.folder is not None:
            release(self.folder)
            self.folder = None

    def _start(self, config, multirun: bool) -> None:
        from omegaconf import OmegaConf

        _LAUNCHED["hydra"] = True
        dir_key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
        out = OmegaConf.select(config, "out", default=None)
        label = f"out={out}" if out else f"{dir_key}={OmegaConf.select(config, dir_key)}"
        folder = out or str(OmegaConf.select(config, dir_key))
        user = _user_set(config)
        try:
            if not multirun:
                _prevalidate(config)
            self.folder = str(acquire(folder, label))
        except UserError as exc:
            self._refuse(config, multirun, dir_key, label, exc)
            return
        _REFUSED.pop("run", None)
        updates = {}
        if out and dir_key not in user:  # Hydra's folder is out= itself; the user named none of Hydra's
            updates = {dir_key: self.folder}
            if "hydra.output_subdir" not in user:
                updates["hydra.output_subdir"] = None  # the manifest or record holds the config
        if multirun:  # the jobs (in a launcher's processes too) may lock their folders inside this one
            updates[f"++hydra.job.env_set.{SWEEP_ENV}"] = self.folder
        if updates:
            _hydra_set(config, updates, as_overrides=multirun)

    def _refuse(self, config, multirun: bool, dir_key: str, label: str, exc: UserError) -> None:
        tmp = tempfile.mkdtemp(prefix="hrcsim-refused-")
        atexit.register(shutil.rmtree, tmp, True)
        updates = {dir_key: tmp, "hydra.output_subdir": None}
        if multirun:
            updates[f"++hydra.job.env_set.{REFUSED_ENV}"] = label
        else:
            _REFUSED["run"] = exc
        _hydra_set(config, updates, as_overrides=multirun)
