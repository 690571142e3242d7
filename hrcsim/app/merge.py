"""``hrcsim merge OUT SHARD_DIR...``: the shards of one cell joined into the folder the whole run writes.

A cell too large for one worker runs as ``hrcsim run ... shard=i/k out=DIR_i`` for i = 0..k-1
(by hand, as array jobs, or as a sweep over ``shard=0/k,...``). Shard i holds episodes
``[i*N//k, (i+1)*N//k)`` of the cell, each with the PRNG stream it has in the whole run. The
merge checks that the folders are every shard of one config, each verified, then writes
``OUT/episodes.parquet``, ``trajectories.parquet`` and ``actions.parquet`` (the shards' rows in
order, ``row`` renumbered) and a manifest with the whole cell's config hash: ``OUT`` is the folder
``hrcsim run`` without ``shard`` would write (it skips it as complete), and ``hrcsim report``
reads it like any cell. The files are byte for byte the whole run's, except ``cache_hits``,
which counts plan reuse inside the process that ran the episode.
"""

from __future__ import annotations

import time
from pathlib import Path

from hrcsim.app import output
from hrcsim.errors import UserError
from hrcsim.run import health, manifest, results

TABLES = ("episodes.parquet", "trajectories.parquet", "actions.parquet")
ROW_COLUMN = "row"  # trajectories and actions: the episode's row in episodes.parquet
HEALTH_COLUMNS = ("status", "n_decisions", "n_fallback_plans", "n_wall_limited_plans")  # what health.assess reads
SUMMED_TIMING = ("stepping_s", "planning_s", "transfer_s", "compile_s", "total_s", "rest_s", "rounds", "decisions")


class MergeError(UserError):
    """Folders that are not the shards of one cell."""


def whole_config(cfg_dict: dict, out: Path) -> dict:
    """The config of the whole cell a shard belongs to (``shard`` null, ``out`` the merged folder)."""
    return {**cfg_dict, manifest.SHARD_KEY: None, "out": str(out)}


def _differing(a: dict, b: dict, prefix: str = "") -> list[str]:
    keys = []
    for k in sorted(set(a) | set(b)):
        x, y = a.get(k), b.get(k)
        if isinstance(x, dict) and isinstance(y, dict):
            keys += _differing(x, y, f"{prefix}{k}.")
        elif x != y:
            keys.append(f"{prefix}{k}: {x!r} / {y!r}")
    return keys


def shards(folders: list[Path]) -> list[tuple[Path, dict]]:
    """``(folder, manifest)`` of every shard, in shard order; ``MergeError`` unless they are all k shards of one cell."""
    if not folders:
        raise MergeError("merge: no shard folders given")
    found = []
    for d in folders:
        v = manifest.verify(d)
        if not v.ok:
            raise MergeError(f"merge: {d} is not a finished shard ({v.reason}); run its hrcsim run ... shard=i/k "
                             "again (it resumes), then merge")
        sh = v.manifest.get(manifest.SHARD_KEY)
        if not isinstance(sh, dict):
            raise MergeError(f"merge: {d} holds a whole cell (shard=null), not a shard; allowed: the folders of "
                             "hrcsim run ... shard=i/k")
        found.append((d, v.manifest))
    d0, m0 = found[0]
    h0 = manifest.config_hash(whole_config(m0["config"], Path(".")))
    for d, m in found[1:]:
        if manifest.config_hash(whole_config(m["config"], Path("."))) != h0:
            diff = [k for k in _differing(manifest.hashed_config(m0["config"]), manifest.hashed_config(m["config"]))
                    if not k.startswith(manifest.SHARD_KEY + ":")]
            raise MergeError(f"merge: {d} is a shard of another cell than {d0} ({'; '.join(diff[:4])})")
    ks = sorted({m[manifest.SHARD_KEY]["k"] for _, m in found})
    if len(ks) > 1:
        raise MergeError(f"merge: the folders split the cell into different numbers of shards ({ks}); allowed: "
                         "the k folders of one shard=i/k split")
    k = ks[0]
    by_i: dict[int, list[Path]] = {}
    for d, m in found:
        by_i.setdefault(m[manifest.SHARD_KEY]["i"], []).append(d)
    twice = {i: ds for i, ds in by_i.items() if len(ds) > 1}
    if twice:
        i, ds = next(iter(twice.items()))
        raise MergeError(f"merge: shard {i}/{k} is given twice ({ds[0]}, {ds[1]})")
    missing = [f"{i}/{k}" for i in range(k) if i not in by_i]
    if missing:
        raise MergeError(f"merge: shard(s) {', '.join(missing)} missing; all {k} shards of the cell are needed "
                         f"(given: {', '.join(f'{i}/{k}' for i in sorted(by_i))})")
    return sorted(found, key=lambda dm: dm[1][manifest.SHARD_KEY]["i"])


def run_merge(out: str, folders: list[str], overwrite: bool = False) -> Path:
    """Merge the shard ``folders`` into ``out``; the merged folder (skipped when it already verifies)."""
    from omegaconf import OmegaConf

    from hrcsim import config, validate

    out_p = Path(out)
    for f in folders:
        a, b = out_p.resolve(), Path(f).resolve()
        if a == b or a in b.parents or b in a.parents:
            raise MergeError(f"merge: out={out} {'is' if a == b else 'holds or lies in'} the shard folder {f}: the merge "
                             "would replace the shards it reads; choose a folder apart from them (nothing was written)")
    parts = shards([Path(f) for f in folders])
    m0 = parts[0][1]
    cfg = whole_config(m0["config"], out_p)
    want = manifest.config_hash(cfg)
    with output.claim(out_p, f"out={out}", "run", cfg, overwrite=overwrite) as claim:
        if manifest.verify(out_p, want).ok:
            print(f"hrcsim merge: {out_p} is complete (manifest verified), skipped")
            return out_p
        manifest.clear(out_p)
        claim.remove_replaced()
        t0 = time.perf_counter()
        offsets = [m[manifest.SHARD_KEY]["lo"] for _, m in parts]
        names = [t for t in TABLES if t in m0["files"]]
        paths = []
        for name in names:
            p = results.concat_parquet([d / name for d, _ in parts], out_p / name,
                                       ROW_COLUMN if name != "episodes.parquet" else None, offsets)
            print(f"  wrote {p}")
            paths.append(p)
        import pandas as pd

        obj = validate.typed(OmegaConf.merge(OmegaConf.structured(config.RunConfig), cfg))
        # the columns the health check reads, not the whole table (a merged cell may be 10^6 rows)
        h = health.assess(obj, pd.read_parquet(out_p / "episodes.parquet", columns=list(HEALTH_COLUMNS)))
        timing = {}
        for _, m in parts:
            for key in SUMMED_TIMING:
                if key in (m.get("timing") or {}):
                    timing[key] = timing.get(key, 0) + m["timing"][key]
        merged_from = [{"folder": str(d.resolve()), "shard": m[manifest.SHARD_KEY], "config_hash": m["config_hash"],
                        "host": m.get("host"), "wall_s": m.get("wall_s")} for d, m in parts]
        overrides = [o for o in m0.get("overrides", []) if not o.split("=", 1)[0].lstrip("+") in ("shard", "out")]
        mpath = manifest.write(
            out_p, cfg, paths, cell=m0.get("cell"), overrides=overrides,
            wall_s=round(sum(m.get("wall_s") or 0 for _, m in parts), 3),
            # the shards' code and libraries (each shard verified against this code): what computed the rows
            extra={"code": m0.get("code"), "env": m0.get("env"), "timing": timing, "merged_from": merged_from,
                   "merge_s": round(time.perf_counter() - t0, 3)} | h.manifest_extra(cfg),
        )
        print(f"  wrote {mpath}")
        print(f"hrcsim merge: {len(parts)} shards, {h.episodes} episodes -> {out_p}")
        h.raise_if_degraded("merge", out_p)
    return out_p
