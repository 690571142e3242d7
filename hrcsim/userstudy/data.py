"""Loader of the converted user-study logs (``study/dev`` and folders like it).

Every file is read with the ``csv`` / ``json`` standard modules, checked row by
row against a fixed schema (exact header, type and allowed values of each
column), and only then turned into a pandas frame. A bad row raises
``StudyDataError`` naming the file, the 1-based line (the CSV header is line 1)
and the problem. The column meanings are in ``study/README.md``.
"""

from __future__ import annotations

import csv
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

    def session_keys(self) -> list[tuple[int, int]]:
        """(id, task) of every session, in tasks.csv order."""
        return list(zip(self.tasks["id"], self.tasks["task"]))


def load_study(path: str | Path) -> StudyFrames:
    """Load and validate every file of a study folder."""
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

    return StudyFrames(
        path=root,
        participants=parts,
        tasks=tasks,
        human_actions=frames["human_actions.csv"],
        robot_actions=frames["robot_actions.csv"],
        estimates=frames["estimates.csv"],
        beliefs=beliefs,
        patterns=read_patterns(root / PATTERN_FILE),
    )


def default_study_dir() -> Path:
    """The shared study folder: ``$HRCSIM_STUDY_DIR``, else ``shared/study`` beside the repository."""
    env = os.environ.get(STUDY_DIR_ENV)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / "shared" / "study"
