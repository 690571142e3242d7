"""Loader of the converted user-study logs (``study/dev`` and folders like it).

Every file is read with the ``csv`` / ``json`` standard modules, checked row by
row against a fixed schema (exact header, type and allowed values of each
column), and only then turned into a pandas frame. A bad row raises
``StudyDataError`` naming the file, the 1-based line (the CSV header is line 1)
and the problem. The column meanings are in ``study/README.md``.

A file can fit its schema and still not be the file it should be (a CSV cut at
a line boundary reads as a shorter, valid file). So a folder's files are then
checked against an **integrity record** (rows, bytes and SHA-256 per file,
``check_integrity``): a ``manifest.json`` beside them when there is one
(``write_integrity_record`` writes it), else the record of the public study
set whose files these are, shipped in ``hrcsim/data/study_manifest.json``
(``write_known_records`` makes it from the real folders). A file that differs
from its record is refused, naming the file and what differs. Every session is
then checked for completeness (``incomplete_sessions``): its rows are as many
as ``tasks.csv`` says, and its actions fill the 20 spots.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pandas as pd

from hrcsim.errors import UserError
from hrcsim.model.task import COLORS, N_SPOTS, SPOTS_PER_WORKSPACE, N_WORKSPACES


class StudyDataError(UserError):
    """A study file is missing, malformed or inconsistent."""


# ---------------------------------------------------------------------------
# Vocabularies (study/README.md §2, §5, §6)

PATTERNS = ("B", "C", "D")  # the robot tasks; A was the training task without a robot log
INTERVIEW_CODES = ("L", "CL", "CF", "F", "NC", "NF")
INTERVIEW_ANSWERS = ("yes", "no", "somehow", "")
HUMAN_TYPES = (
    "Human",
    "Assigned_to_Robot",
    "Assigned_to_Human",
    "Cancel_Assign",
    "Cancel_Wrong_Assign",
    "Reject",
    "Return",
    "Wrong_Return",
    "Correct_Return",
)
ROBOT_TYPES = ("Robot", "Assigned_to_Robot", "Assigned_to_Human", "Human_by_Robot", "Return", "Reject")
SUBTASK_RULES = ("plain", "strip_2digit_prefix", "strip_300_prefix")
BELIEF_VARIABLES = ("alpha_f", "alpha_e")
N_TASKS_PER_PARTICIPANT = 3
N_MODES = 6
# Logged round-trip distances per block (README §3): human close / far, robot near / far.
HUMAN_TRAVEL = (0.0, 7.0, 17.0)
ROBOT_TRAVEL = (0.0, 4.0, 12.0)
PROB_SUM_TOL = 1e-6  # a logged belief vector must sum to 1 within this
BLOCKS_PER_COLOR = 5  # every pattern holds five blocks of each color

# ---------------------------------------------------------------------------
# Cell parsers: each returns the typed value or raises ValueError with a reason.

Parser = Callable[[str], object]


def _int(lo: int | None = None, hi: int | None = None) -> Parser:
    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            raise ValueError(f"{s!r} is not an integer") from None
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise ValueError(f"{v} is outside [{lo}, {hi}]")
        return v

    return parse


def _float(lo: float | None = None, hi: float | None = None) -> Parser:
    def parse(s: str) -> float:
        try:
            v = float(s)
        except ValueError:
            raise ValueError(f"{s!r} is not a number") from None
        if not math.isfinite(v):
            raise ValueError(f"{s!r} is not a finite number")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise ValueError(f"{v} is outside [{lo}, {hi}]")
        return v

    return parse


def _optional(inner: Parser) -> Parser:
    def parse(s: str):
        return None if s == "" else inner(s)

    return parse


def _choice(values, cast: Callable = str) -> Parser:
    def parse(s: str):
        try:
            v = cast(s)
        except ValueError:
            raise ValueError(f"{s!r} is not one of {list(values)}") from None
        if v not in values:
            raise ValueError(f"{s!r} is not one of {list(values)}")
        return v

    return parse


def _text(s: str) -> str:
    return s


def _date(s: str) -> str:
    if not re.fullmatch(r"\d{4}-\d{2}-\d{2}", s):
        raise ValueError(f"{s!r} is not a YYYY-MM-DD date")
    pd.Timestamp(s)  # rejects impossible dates
    return s


def _empty(s: str) -> None:
    if s != "":
        raise ValueError(f"expected an empty cell, got {s!r}")
    return None


_ID = _int(0)
_TASK = _int(1, N_TASKS_PER_PARTICIPANT)
_PATTERN = _choice(PATTERNS)
_SEQ = _int(0)
_TIME = _float(0.0)
_ANY_FLOAT = _float()
_COUNT = _int(0)
_FLAG = _choice((0, 1), int)
_PROB = _float(0.0, 1.0)

KEYS = {"id": _ID, "task": _TASK, "pattern": _PATTERN}

SCHEMAS: dict[str, dict[str, Parser]] = {
    "participants.csv": {
        "id": _ID,
        "mode": _int(1, N_MODES),
        "mode_label": _text,
        "pattern_task1": _PATTERN,
        "pattern_task2": _PATTERN,
        "pattern_task3": _PATTERN,
        "pattern_numbers": _text,
        "interview_style": _text,
        "interview_code": _choice(INTERVIEW_CODES),
        "interview_physical_effort": _choice(INTERVIEW_ANSWERS),
        "interview_time": _choice(INTERVIEW_ANSWERS),
        "interview_helpfulness": _choice(INTERVIEW_ANSWERS),
        "task0_errors": _COUNT,
    },
    "tasks.csv": {
        **KEYS,
        "task_file": _text,
        "source_folder": _text,
        "pattern_number": _int(2, 4),
        "reconstructed_constant_robot_durations": _FLAG,
        "first_commit_date": _date,
        "t_experiment_start": _TIME,
        "t_experiment_end": _TIME,
        "collaboration_time": _TIME,
        "t_last_estimate": _TIME,
        **{c: _COUNT for c in (
            "n_human_actions", "n_robot_actions", "n_estimates",
            "n_alpha_f_beliefs", "n_alpha_e_beliefs",
        )},
        "human_travel_total": _TIME,
        "robot_travel_total": _TIME,
        **{f"h_{t}": _COUNT for t in (
            "Human", "Assigned_to_Human", "Assigned_to_Robot", "Cancel_Assign",
            "Cancel_Wrong_Assign", "Return", "Wrong_Return", "Correct_Return", "Reject",
        )},
        **{f"r_{t}": _COUNT for t in (
            "Robot", "Assigned_to_Robot", "Assigned_to_Human", "Human_by_Robot", "Return", "Reject",
        )},
        "human_errors": _COUNT,
        "spots_filled_check": _COUNT,
    },
    "human_actions.csv": {
        **KEYS,
        "seq": _SEQ,
        "t": _TIME,
        "t_since_start": _ANY_FLOAT,
        "type": _choice(HUMAN_TYPES),
        "subtask": _empty,
        "subtask_raw": _int(),
        "travel_distance": _choice(HUMAN_TRAVEL, float),
        "raw_start": _ANY_FLOAT,
        "raw_time": _ANY_FLOAT,
    },
    "robot_actions.csv": {
        **KEYS,
        "seq": _SEQ,
        "t_decision": _TIME,
        "t_action_start": _TIME,
        "t_end": _TIME,
        "planning_time": _float(0.0),
        "action_time": _float(0.0),
        "plan_action_time": _float(0.0),
        "t_decision_since_start": _ANY_FLOAT,
        "type": _choice(ROBOT_TYPES),
        "subtask": _int(0, N_SPOTS - 1),
        "subtask_raw": _int(0),
        "subtask_rule": _choice(SUBTASK_RULES),
        "n_tasks_prefix": _optional(_int(0)),
        "workspace": _int(1, N_WORKSPACES),
        "spot": _int(1, SPOTS_PER_WORKSPACE),
        "spot_color": _choice(COLORS),
        "travel_distance": _choice(ROBOT_TRAVEL, float),
    },
    "estimates.csv": {
        **KEYS,
        "seq": _SEQ,
        "t": _TIME,
        "t_norm": _float(0.0, 1.0),
        "p_f": _PROB,
        "p_e": _PROB,
        "repeat_of_prev": _FLAG,
    },
}

# Integer columns whose cells may be empty: stored as pandas' nullable Int64.
NULLABLE_INT = {"n_tasks_prefix", "subtask"}
BELIEF_KEYS = ("id", "task", "pattern", "t", "variable", "grid", "prob", "mean")
PATTERN_FILE = "patterns.json"
STUDY_DIR_ENV = "HRCSIM_STUDY_DIR"  # overrides the default location of the study folder
BELIEF_FILE = "beliefs.jsonl"


def _fail(path: Path, line: int, msg: str):
    raise StudyDataError(f"{path.name} line {line}: {msg}")


def read_csv_checked(path: Path, schema: dict[str, Parser]) -> pd.DataFrame:
    """Read one CSV file, refusing any row that does not fit ``schema``."""
    if not path.is_file():
        raise StudyDataError(f"{path.name}: file not found in {path.parent}")
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        expected = list(schema)
        if header != expected:
            got = header or []
            missing = [c for c in expected if c not in got]
            extra = [c for c in got if c not in expected]
            detail = f"missing {missing}, unexpected {extra}" if (missing or extra) else "columns out of order"
            _fail(path, 1, f"header does not match the expected columns ({detail})")
        parsers = list(schema.values())
        columns: dict[str, list] = {c: [] for c in expected}
        for row in reader:
            line = reader.line_num
            if len(row) != len(expected):
                _fail(path, line, f"{len(row)} fields, expected {len(expected)}")
            for name, parse, cell in zip(expected, parsers, row):
                try:
                    columns[name].append(parse(cell))
                except ValueError as err:
                    _fail(path, line, f"column {name!r}: {err}")
    frame = pd.DataFrame(columns)
    for name in NULLABLE_INT & set(frame.columns):
        if frame[name].dtype == object:
            frame[name] = frame[name].astype("Int64")
    return frame


def _check_sorted(frame: pd.DataFrame, path: Path, keys: list[str], seq: str = "seq") -> None:
    """Event files list each session's rows in logging order: seq 0, 1, 2, ..."""
    expected = frame.groupby(keys, sort=False).cumcount()
    bad = (frame[seq] != expected).to_numpy().nonzero()[0]
    if bad.size:
        i = int(bad[0])
        _fail(path, i + 2, f"seq {frame[seq].iat[i]} breaks the 0, 1, 2, ... order of its session")


def _check_sessions(frame: pd.DataFrame, path: Path, sessions: dict[tuple[int, int], str]) -> None:
    """Every row's (id, task) is a session of tasks.csv with the same pattern."""
    for i, (pid, task, pat) in enumerate(zip(frame["id"], frame["task"], frame["pattern"])):
        known = sessions.get((pid, task))
        if known is None:
            _fail(path, i + 2, f"session ({pid}, task {task}) is not in tasks.csv")
        if known != pat:
            _fail(path, i + 2, f"pattern {pat!r} differs from tasks.csv's {known!r} for ({pid}, {task})")


def read_beliefs(path: Path, sessions: dict | None = None) -> pd.DataFrame:
    """beliefs.jsonl: one logged alpha_f / alpha_e distribution per line.

    With ``sessions`` ({(id, task): pattern}), a line of an unknown session is refused.
    """
    if not path.is_file():
        raise StudyDataError(f"{path.name}: file not found in {path.parent}")
    rows = []
    with path.open(encoding="utf-8") as fh:
        for line, text in enumerate(fh, start=1):
            if not text.strip():
                continue
            try:
                obj = json.loads(text)
            except json.JSONDecodeError as err:
                _fail(path, line, f"invalid JSON ({err.msg})")
            if not isinstance(obj, dict) or sorted(obj) != sorted(BELIEF_KEYS):
                _fail(path, line, f"expected an object with keys {list(BELIEF_KEYS)}")
            try:
                pid = _ID(str(obj["id"]))
                task = _TASK(str(obj["task"]))
                pat = _PATTERN(str(obj["pattern"]))
                t = _TIME(str(obj["t"]))
                var = _choice(BELIEF_VARIABLES)(str(obj["variable"]))
                grid = [float(x) for x in obj["grid"]]
                prob = [float(x) for x in obj["prob"]]
                mean = float(obj["mean"])
            except (ValueError, TypeError) as err:
                _fail(path, line, f"bad field ({err})")
            if sessions is not None and sessions.get((pid, task)) != pat:
                _fail(path, line, f"session ({pid}, task {task}, pattern {pat}) is not in tasks.csv")
            if len(grid) < 2 or len(grid) != len(prob):
                _fail(path, line, f"grid ({len(grid)}) and prob ({len(prob)}) lengths differ or are < 2")
            if any(p < 0 or not math.isfinite(p) for p in prob) or abs(sum(prob) - 1) > PROB_SUM_TOL:
                _fail(path, line, "prob is not a probability vector")
            rows.append({"id": pid, "task": task, "pattern": pat, "t": t, "variable": var,
                         "grid": grid, "prob": prob, "mean": mean})
    return pd.DataFrame(rows, columns=list(BELIEF_KEYS))


def read_patterns(path: Path) -> dict[str, list[str]]:
    """patterns.json -> {letter: 20 colors in subtask order} for B, C and D."""
    if not path.is_file():
        raise StudyDataError(f"{path.name}: file not found in {path.parent}")
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
        table = obj["patterns"]
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise StudyDataError(f"{path.name}: not a patterns file ({err})") from None
    out = {}
    for letter in PATTERNS:
        rows = table.get(letter, {}).get("colors")
        flat = [c for row in rows or [] for c in row]
        ok = (
            rows is not None
            and len(rows) == N_WORKSPACES
            and all(len(r) == SPOTS_PER_WORKSPACE for r in rows)
            and all(c in COLORS for c in flat)
            and all(flat.count(c) == BLOCKS_PER_COLOR for c in COLORS)
        )
        if not ok:
            raise StudyDataError(f"{path.name}: pattern {letter} is not a 4 x 5 grid of known colors, 5 of each")
        out[letter] = flat
    return out


# ---------------------------------------------------------------------------
# Integrity records: rows, bytes and SHA-256 of every file of a study folder

INTEGRITY_FORMAT = "hrcsim-study-data/1"
INTEGRITY_FILE = "manifest.json"  # a folder's own record, beside its files
KNOWN_RECORDS = Path(__file__).resolve().parents[1] / "data" / "study_manifest.json"  # the public sets
DATA_FILES = (*SCHEMAS, BELIEF_FILE, PATTERN_FILE)
SHARED_FILES = (PATTERN_FILE,)  # the same in every set: it does not say which set a folder is


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _rows(path: Path) -> int | None:
    """Data rows of a file: CSV records after the header, non-empty JSON Lines; None for a JSON file."""
    if path.suffix == ".csv":
        with path.open(newline="", encoding="utf-8") as fh:
            return max(0, sum(1 for _ in csv.reader(fh)) - 1)
    if path.suffix == ".jsonl":
        with path.open(encoding="utf-8") as fh:
            return sum(1 for line in fh if line.strip())
    return None


def file_record(path: Path) -> dict:
    """{"rows", "bytes", "sha256"} of one file."""
    path = Path(path)
    return {"rows": _rows(path), "bytes": path.stat().st_size, "sha256": _sha256(path)}


def integrity_record(folder: str | Path) -> dict:
    """The integrity record of a study folder: the record of each of its data files (``DATA_FILES``)."""
    root = Path(folder)
    missing = [n for n in DATA_FILES if not (root / n).is_file()]
    if missing:
        raise StudyDataError(f"{root}: no {', '.join(missing)}: not a complete study folder")
    return {"format": INTEGRITY_FORMAT, "files": {n: file_record(root / n) for n in DATA_FILES}}


def write_integrity_record(folder: str | Path) -> Path:
    """Write ``manifest.json`` beside the files of ``folder`` (its own record, which then wins over the
    shipped ones): for a study folder of your own, or one meant to differ from the public set."""
    path = Path(folder) / INTEGRITY_FILE
    path.write_text(json.dumps(integrity_record(folder), indent=1) + "\n", encoding="utf-8")
    return path


def write_known_records(study_root: str | Path | None = None, dest: str | Path = KNOWN_RECORDS) -> Path:
    """Make ``hrcsim/data/study_manifest.json`` from the real study folders: the record of every folder
    of ``study_root`` (default ``default_study_dir()``) that holds a ``tasks.csv``, by folder name.

    Run it once when the public data change (``python -c "from hrcsim.userstudy.data import
    write_known_records; write_known_records()"``); the files are read, never written."""
    root = Path(study_root) if study_root is not None else default_study_dir()
    sets = {d.name: integrity_record(d)["files"] for d in sorted(root.iterdir())
            if d.is_dir() and (d / "tasks.csv").is_file()}
    if not sets:
        raise StudyDataError(f"{root}: no study folder (a folder with tasks.csv) in it")
    out = {"format": INTEGRITY_FORMAT, "source": "lead-follow cobot user study, converted logs (study/README.md)",
           "made_by": "hrcsim.userstudy.data.write_known_records", "sets": sets}
    dest = Path(dest)
    dest.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return dest


def _known_sets() -> dict:
    try:
        obj = json.loads(KNOWN_RECORDS.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return obj.get("sets", {}) if isinstance(obj, dict) and obj.get("format") == INTEGRITY_FORMAT else {}


@dataclass(frozen=True)
class Integrity:
    """How a folder's files were checked: against which record, or not at all (``record`` None)."""

    record: str | None  # "manifest.json beside the files", "the public study set 'dev' (...)", or None
    files: int = 0

    @property
    def verified(self) -> bool:
        return self.record is not None

    def text(self) -> str:
        if not self.verified:
            return ("not checked: no manifest.json beside the files, and they are no known study set's "
                    "(hrcsim/data/study_manifest.json)")
        return f"{self.files} files match {self.record}"


def _differences(root: Path, expected: dict) -> list[str]:
    """What differs between the files of ``root`` and a record ({name: {"rows", "bytes", "sha256"}})."""
    out = []
    for name in DATA_FILES:
        rec = expected.get(name)
        if rec is None:
            out.append(f"{name}: not in the record")
            continue
        path = root / name
        if not path.is_file():
            out.append(f"{name}: file missing")
            continue
        got = file_record(path)
        if got["sha256"] == rec.get("sha256"):
            continue
        parts = []
        if got["rows"] != rec.get("rows"):
            parts.append(f"{got['rows']} data rows, the record has {rec.get('rows')}")
        if got["bytes"] != rec.get("bytes"):
            parts.append(f"{got['bytes']} bytes, the record has {rec.get('bytes')}")
        parts.append(f"SHA-256 {got['sha256'][:12]}..., the record has {str(rec.get('sha256'))[:12]}...")
        out.append(f"{name}: " + ", ".join(parts))
    return out


def check_integrity(folder: str | Path) -> Integrity:
    """Check a study folder's files against their integrity record; raises ``StudyDataError`` naming each
    file that differs and how.

    The record is ``manifest.json`` beside the files when present; else the shipped record of the public
    set (``KNOWN_RECORDS``) that any of the folder's own files (``patterns.json``, the same in every set,
    aside) match byte for byte. A folder that matches neither is not checked (``Integrity.verified`` false)."""
    root = Path(folder)
    own = root / INTEGRITY_FILE
    if own.is_file():
        try:
            obj = json.loads(own.read_text(encoding="utf-8"))
        except ValueError as err:
            raise StudyDataError(f"{INTEGRITY_FILE}: not valid JSON ({err})") from None
        if not isinstance(obj, dict) or obj.get("format") != INTEGRITY_FORMAT or not isinstance(obj.get("files"), dict):
            raise StudyDataError(f"{INTEGRITY_FILE}: not a study integrity record (format {INTEGRITY_FORMAT!r})")
        where, expected = f"{INTEGRITY_FILE} beside the files", obj["files"]
    else:
        sets = _known_sets()
        shas = {n: _sha256(root / n) for n in DATA_FILES if n not in SHARED_FILES and (root / n).is_file()}
        score = {name: sum(rec.get(n, {}).get("sha256") == h for n, h in shas.items()) for name, rec in sets.items()}
        best = max(score, key=score.get, default=None)
        if best is None or score[best] == 0:
            return Integrity(None)
        where, expected = f"the public study set {best!r} (hrcsim/data/study_manifest.json)", sets[best]
    diff = _differences(root, expected)
    if diff:
        raise StudyDataError(f"{root}: the files do not match {where}: " + "; ".join(diff)
                             + ". Restore them, or, if they are meant to differ, write their own record beside "
                               "them (hrcsim.userstudy.data.write_integrity_record)")
    return Integrity(where, len(DATA_FILES))


# ---------------------------------------------------------------------------
# Completeness of each session


def incomplete_sessions(frames: "StudyFrames") -> dict[tuple[int, int], str]:
    """{(id, task): why} of the sessions whose logs do not reach the end of the task: fewer (or more)
    rows than ``tasks.csv`` counts for them, or actions that do not fill the 20 spots
    (h_Human + h_Assigned_to_Human + r_Robot + r_Assigned_to_Robot + r_Human_by_Robot - h_Wrong_Return,
    study/README.md; 20 in every real session)."""
    keys = frames.session_keys()

    def per_session(df: pd.DataFrame, by=None) -> pd.DataFrame:
        g = df.groupby(["id", "task"] + ([by] if by else [])).size()
        g = g.unstack(fill_value=0) if by else g.to_frame("n")
        return g.reindex(keys, fill_value=0)

    h = per_session(frames.human_actions, "type")
    r = per_session(frames.robot_actions, "type")
    counts = {"human_actions.csv": (per_session(frames.human_actions)["n"], "n_human_actions"),
              "robot_actions.csv": (per_session(frames.robot_actions)["n"], "n_robot_actions"),
              "estimates.csv": (per_session(frames.estimates)["n"], "n_estimates")}

    def col(df, c):
        return df[c] if c in df else pd.Series(0, index=df.index)

    filled = (col(h, "Human") + col(h, "Assigned_to_Human") + col(r, "Robot") + col(r, "Assigned_to_Robot")
              + col(r, "Human_by_Robot") - col(h, "Wrong_Return"))
    tasks = frames.tasks.set_index(["id", "task"])
    out = {}
    for key in keys:
        why = []
        for name, (n, column) in counts.items():
            want = int(tasks.at[key, column])
            if int(n.loc[key]) != want:
                why.append(f"{name} has {int(n.loc[key])} of its rows, tasks.csv {column} says {want}")
        if int(filled.loc[key]) != N_SPOTS:
            why.append(f"its actions fill {int(filled.loc[key])} of {N_SPOTS} spots")
        if why:
            out[(int(key[0]), int(key[1]))] = "; ".join(why)
    return out


@dataclass(frozen=True)
class StudyFrames:
    """The typed tables of one study folder."""

    path: Path
    participants: pd.DataFrame
    tasks: pd.DataFrame
    human_actions: pd.DataFrame
    robot_actions: pd.DataFrame
    estimates: pd.DataFrame
    beliefs: pd.DataFrame
    patterns: dict[str, list[str]]
    integrity: Integrity = Integrity(None)  # how the files were checked against their record

    def session_keys(self) -> list[tuple[int, int]]:
        """(id, task) of every session, in tasks.csv order."""
        return list(zip(self.tasks["id"], self.tasks["task"]))


def load_study(path: str | Path, integrity: bool = True) -> StudyFrames:
    """Load and validate every file of a study folder; then (``integrity``) check the files against
    their integrity record (``check_integrity``), refusing a folder whose files differ from it."""
    root = Path(path)
    if not root.is_dir():
        raise StudyDataError(f"{root}: not a folder")
    frames = {name: read_csv_checked(root / name, schema) for name, schema in SCHEMAS.items()}

    parts = frames["participants.csv"]
    dup = parts["id"].duplicated().to_numpy().nonzero()[0]
    if dup.size:
        _fail(root / "participants.csv", int(dup[0]) + 2, f"participant {parts['id'].iat[dup[0]]} repeated")

    tasks = frames["tasks.csv"]
    known_ids = set(parts["id"])
    sessions: dict[tuple[int, int], str] = {}
    for i, (pid, task, pat) in enumerate(zip(tasks["id"], tasks["task"], tasks["pattern"])):
        if pid not in known_ids:
            _fail(root / "tasks.csv", i + 2, f"participant {pid} is not in participants.csv")
        if (pid, task) in sessions:
            _fail(root / "tasks.csv", i + 2, f"session ({pid}, task {task}) repeated")
        sessions[(pid, task)] = pat

    for name in ("human_actions.csv", "robot_actions.csv", "estimates.csv"):
        _check_sessions(frames[name], root / name, sessions)
        _check_sorted(frames[name], root / name, ["id", "task"])

    beliefs = read_beliefs(root / BELIEF_FILE, sessions)
    patterns = read_patterns(root / PATTERN_FILE)
    checked = check_integrity(root) if integrity else Integrity(None)

    return StudyFrames(
        path=root,
        participants=parts,
        tasks=tasks,
        human_actions=frames["human_actions.csv"],
        robot_actions=frames["robot_actions.csv"],
        estimates=frames["estimates.csv"],
        beliefs=beliefs,
        patterns=patterns,
        integrity=checked,
    )


def default_study_dir() -> Path:
    """The shared study folder: ``$HRCSIM_STUDY_DIR``, else ``shared/study`` beside the repository."""
    env = os.environ.get(STUDY_DIR_ENV)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / "shared" / "study"
