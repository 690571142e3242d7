"""Cell manifests: what a finished cell holds, and the check that it is still valid.

A cell is one ``hrcsim run`` (one human behaviour, one planner, ``n_humans``
episodes) in its own folder. When the cell's Parquet files are written (each
atomically), ``manifest.json`` is written last, also atomically: it is the
commit marker of the cell. A folder without a manifest that verifies is an
unfinished cell; a sweep recomputes it and ``hrcsim report`` ignores it.

The manifest records:

* ``config_hash``: SHA-256 of the resolved job config, without the keys that
  only change how a run executes, not what it computes (``EXECUTION_KEYS``);
  the config itself is stored too;
* ``seed``, ``n_humans``, the cell's parameters and the Hydra overrides;
* ``version`` (hrcsim), the versions of the libraries that can change a result
  (``ENV_PACKAGES``), the git commit when known, and a hash of every hrcsim
  source file that was loaded when the cell ran (``code``);
* ``files``: size, SHA-256 and row count of each Parquet file.

``verify`` says whether a folder holds a finished cell of a given config,
computed by the same code; the first failing check is the reason given.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

FORMAT = "hrcsim-cell/1"
NAME = "manifest.json"
# Keys that do not change what a cell computes (episode i always uses stream
# fold_in(seed, i); batches and worker processes do not change a result; ``render`` and ``study``
# are read by those commands alone, which keep them in their own records' hashes).
EXECUTION_KEYS = ("out", "quiet", "batch_size", "devices", "solver.processes", "solver.min_batch_for_pool",
                  "solver.build", "solver.threads", "render", "study", "overwrite")
# Part i of k of a cell's episodes (``config.shard_span``): a shard is a cell of its own config; its
# manifest's ``shard`` entry says which episodes it holds; null (the whole cell) is left out of the hash.
SHARD_KEY = "shard"
ENV_PACKAGES = ("jax", "jaxlib", "numpy", "ortools")
# hrcsim modules of the output layer (paths relative to the package, or folder prefixes):
# they cannot change a cell's numbers.
NOT_CODE = ("cli.py", "errors.py", "stats.py", "tables.py", "app/", "run/manifest.py", "run/results.py", "paper/sweep.py",
            "paper/report")
DATA_GLOBS = ("data/*.json", "assets/*.xml")

_PKG = Path(__file__).resolve().parent.parent  # the hrcsim package


# --- hashing ---------------------------------------------------------------------------------


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def config_dict(cfg) -> dict:
    """The resolved job config as plain data (a DictConfig, a dataclass or a dict)."""
    from omegaconf import DictConfig, OmegaConf

    if isinstance(cfg, DictConfig):
        d = OmegaConf.to_container(cfg, resolve=True)
    elif isinstance(cfg, dict):
        d = json.loads(json.dumps(cfg, default=str))
    else:
        d = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)
    d.pop("hydra", None)
    return d


def _drop(d: dict, dotted: str) -> None:
    *path, last = dotted.split(".")
    for k in path:
        d = d.get(k)
        if not isinstance(d, dict):
            return
    d.pop(last, None)


def hashed_config(cfg_dict: dict, keep: tuple = ()) -> dict:
    """The part of the config that decides what a cell computes (and the ``EXECUTION_KEYS`` in ``keep``:
    ``render`` for ``hrcsim render``, whose pictures they are)."""
    d = json.loads(json.dumps(cfg_dict, default=str))
    for k in EXECUTION_KEYS:
        if k not in keep:
            _drop(d, k)
    if d.get(SHARD_KEY, "") is None:  # a whole cell hashes as it did before shards existed
        d.pop(SHARD_KEY)
    return d


def config_hash(cfg_dict: dict, keep: tuple = ()) -> str:
    blob = json.dumps(hashed_config(cfg_dict, keep), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def code_files() -> list[Path]:
    """The hrcsim source files loaded in this process, and the package data."""
    files = set()
    for name, mod in list(sys.modules.items()):
        if not (name == "hrcsim" or name.startswith("hrcsim.")):
            continue
        f = getattr(mod, "__file__", None)
        if not f:
            continue
        p = Path(f).resolve()
        if _PKG not in p.parents or p.relative_to(_PKG).as_posix().startswith(NOT_CODE):
            continue
        files.add(p)
    for g in DATA_GLOBS:
        files.update(p.resolve() for p in _PKG.glob(g))
    return sorted(files)


_LOADED_HASHES: dict[Path, str] = {}  # hashed once per process: the code this process loaded


def code_record(files=None) -> dict:
    """{path relative to the package: sha256} of the given (or loaded) source files.

    Each file is hashed the first time this process asks, so that a file edited
    while a long sweep runs in one process is not recorded with the new content.
    """
    files = code_files() if files is None else files
    out = {}
    for p in files:
        p = Path(p).resolve()
        if p not in _LOADED_HASHES:
            _LOADED_HASHES[p] = sha256_file(p)
        out[str(p.relative_to(_PKG))] = _LOADED_HASHES[p]
    return out


def env_record() -> dict:
    from importlib import metadata

    out = {"python": sys.version.split()[0]}
    for p in ENV_PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    return out


def git_commit() -> str | None:
    try:
        r = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=_PKG, capture_output=True, text=True, timeout=5, check=False
        )
        if r.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", str(_PKG)],
            cwd=_PKG, capture_output=True, text=True, timeout=5, check=False,
        )
        return r.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def version() -> str:
    from hrcsim import __version__

    return __version__


# --- writing ---------------------------------------------------------------------------------


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def parquet_rows(path: Path) -> int:
    import pyarrow.parquet as pq

    return int(pq.read_metadata(path).num_rows)


def clear(cell_dir: Path) -> None:
    """Before a cell is (re)computed: drop its manifest and any temp file a killed run left."""
    cell_dir = Path(cell_dir)
    if not cell_dir.is_dir():
        return
    (cell_dir / NAME).unlink(missing_ok=True)
    for p in cell_dir.glob(".*.tmp-*"):
        p.unlink(missing_ok=True)


def write(cell_dir: Path, cfg_dict: dict, files: list[Path], *, cell: dict | None = None,
          overrides: list[str] | None = None, wall_s: float | None = None, extra: dict | None = None) -> Path:
    """Write the manifest of a finished cell (after its files); returns its path."""
    cell_dir = Path(cell_dir)
    recs = {}
    for p in files:
        p = Path(p)
        recs[p.name] = {"bytes": p.stat().st_size, "sha256": sha256_file(p), "rows": parquet_rows(p)}
    m = {
        "format": FORMAT,
        "name": cell_dir.name,
        "config_hash": config_hash(cfg_dict),
        "seed": cfg_dict.get("seed"),
        "n_humans": cfg_dict.get("n_humans"),
        "rows": recs.get("episodes.parquet", {}).get("rows"),
        "cell": cell or {},
        "overrides": list(overrides or []),
        "version": version(),
        "git": git_commit(),
        "env": env_record(),
        "code": code_record(),
        "files": recs,
        "wall_s": wall_s,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "host": socket.gethostname(),
        "config": cfg_dict,
    }
    if extra:
        m.update(extra)
    path = cell_dir / NAME
    _atomic_write_text(path, json.dumps(m, indent=1, sort_keys=False, default=str) + "\n")
    return path


# --- checking --------------------------------------------------------------------------------


@dataclass
class Verdict:
    ok: bool
    reason: str
    manifest: dict | None = None

    def __bool__(self) -> bool:
        return self.ok


DEGRADED_SUFFIX = "+degraded"  # a degraded run's manifest format: FORMAT + this (hrcsim.run.health)


def load(cell_dir: Path) -> dict | None:
    p = Path(cell_dir) / NAME
    try:
        m = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    return m if isinstance(m, dict) and m.get("format") == FORMAT else None


def verify(cell_dir: Path, expected_hash: str | None = None, *, same_code: bool = True) -> Verdict:
    """Is ``cell_dir`` a finished cell (of config ``expected_hash``, by this code when ``same_code``)?"""
    cell_dir = Path(cell_dir)
    p = cell_dir / NAME
    if not p.exists():
        return Verdict(False, "no manifest")
    m = load(cell_dir)
    if m is None:
        try:
            raw = json.loads(p.read_text())
        except (OSError, ValueError):
            raw = None
        if isinstance(raw, dict) and raw.get("format") == FORMAT + DEGRADED_SUFFIX:
            problems = (raw.get("health") or {}).get("problems") or ["see its manifest's health entry"]
            return Verdict(False, f"the earlier run was degraded ({'; '.join(problems)})")
        return Verdict(False, "manifest unreadable")
    if expected_hash is not None and m.get("config_hash") != expected_hash:
        return Verdict(False, "config differs from the manifest's", m)
    if same_code:
        if m.get("version") != version():
            return Verdict(False, f"hrcsim version {m.get('version')} != {version()}", m)
        env = env_record()
        for k, v in (m.get("env") or {}).items():
            if k != "python" and env.get(k) != v:
                return Verdict(False, f"{k} {v} != {env.get(k)}", m)
        code = m.get("code") or {}
        for rel, h in code.items():
            f = _PKG / rel
            if not f.exists() or sha256_file(f) != h:
                return Verdict(False, f"source file {rel} changed", m)
    files = m.get("files") or {}
    if "episodes.parquet" not in files:
        return Verdict(False, "manifest lists no episodes.parquet", m)
    for name, rec in files.items():
        f = cell_dir / name
        if not f.exists():
            return Verdict(False, f"{name} missing", m)
        if f.stat().st_size != rec.get("bytes"):
            return Verdict(False, f"{name} size differs", m)
        if sha256_file(f) != rec.get("sha256"):
            return Verdict(False, f"{name} checksum differs", m)
    n = m.get("n_humans")
    if isinstance(m.get(SHARD_KEY), dict):  # a shard holds episodes [lo, hi) of the cell
        n = m[SHARD_KEY].get("hi", 0) - m[SHARD_KEY].get("lo", 0)
    if n is not None and files["episodes.parquet"].get("rows") != n:
        return Verdict(False, f"episodes.parquet holds {files['episodes.parquet'].get('rows')} rows, not {n}", m)
    return Verdict(True, "verified", m)
