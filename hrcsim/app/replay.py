"""``hrcsim replay data=PATH out=PATH``: the real study sessions through the estimator.

The arguments are checked and ``out=`` is checked, locked and guarded (``hrcsim.app.output``)
before the replay starts; ``hrcsim-output.json`` is written last.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from hrcsim.app import output, progress
from hrcsim.errors import UserError
from hrcsim.userstudy import replay as study_replay

TRUE = ("1", "true", "yes")


def _files(folder: Path) -> dict:
    """{relative path: (size, mtime)} of the files under ``folder`` (hidden ones left out)."""
    out = {}
    for f in folder.rglob("*"):
        rel = f.relative_to(folder)
        if f.is_file() and not any(part.startswith(".") for part in rel.parts):
            st = f.stat()
            out[rel.as_posix()] = (st.st_size, st.st_mtime_ns)
    return out


def _check(args: list[str]) -> dict:
    """The ``key=value`` arguments as a dict, refused before any work when the replay could not start."""
    kv = {}
    for item in args:
        key, sep, value = item.partition("=")
        if not sep:
            raise UserError(f"replay: expected key=value, got {item!r}")
        kv[key.strip()] = value.strip()
    if "data" not in kv or "out" not in kv:
        raise UserError("hrcsim replay needs data=PATH and out=PATH")
    rules = {f.name for f in dataclasses.fields(study_replay.ReplayRules)}
    for key in kv:
        if key.startswith("rules.") and key[len("rules."):] not in rules:
            raise UserError(f"unknown replay rule {key[len('rules.'):]!r}; known: {sorted(rules)}")
    if not Path(kv["data"]).expanduser().exists():
        raise UserError(f"data={kv['data']}: not found")
    return kv


def run_replay(args: list[str]) -> dict:
    args = [str(a) for a in args]
    kv = _check(args)
    overwrite = kv.pop("overwrite", "false").lower() in TRUE
    quiet = kv.pop("quiet", "false").lower() in TRUE
    rest = [a for a in args if a.partition("=")[0].strip() not in ("overwrite", "quiet")]
    out = kv["out"]
    with output.claim(out, f"out={out}", "replay", kv, overwrite=overwrite) as claim:
        note = claim.note()  # another replay's report replaced (overwrite=true), or an unfinished run's files
        if note:
            print(f"hrcsim replay: {note}")
        claim.remove_replaced()
        before = _files(claim.folder)
        try:
            with progress.Steps("replay sessions", "session", quiet) as bar:
                summary = study_replay.main_replay(rest, progress=bar)
        except UserError:
            raise
        except (ValueError, FileNotFoundError) as exc:  # the replay's own argument and file checks
            raise UserError(str(exc)) from None
        now = _files(claim.folder)
        written = [claim.folder / rel for rel, st in now.items() if before.get(rel) != st]
        output.write_record(claim.folder, "replay", kv, written)  # last: the replay is finished
    return summary
