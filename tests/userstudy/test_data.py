"""The study loader: row counts of the dev folder, and refusal of corrupted copies."""

from __future__ import annotations

import shutil

import pytest

from hrcsim.userstudy.data import StudyDataError, default_study_dir, load_study

DEV = default_study_dir() / "dev"
needs_dev = pytest.mark.skipif(not DEV.is_dir(), reason=f"study data not found at {DEV}")

# Row counts of the dev split (study/README.md §1).
DEV_COUNTS = {
    "participants": 23,
    "tasks": 69,
    "human_actions": 1244,
    "robot_actions": 969,
    "estimates": 8144,
    "beliefs": 680,
}


@pytest.fixture(scope="module")
def dev():
    return load_study(DEV)


@needs_dev
def test_dev_row_counts(dev):
    for name, n in DEV_COUNTS.items():
        assert len(getattr(dev, name)) == n, name
    assert (dev.beliefs["variable"] == "alpha_e").sum() == 69
    assert set(dev.patterns) == {"B", "C", "D"}


@needs_dev
def test_dev_types(dev):
    assert dev.human_actions["t"].dtype == float
    assert dev.robot_actions["subtask"].dtype.kind == "i"
    assert dev.robot_actions["subtask"].between(0, 19).all()
    assert dev.human_actions["subtask"].isna().all()
    assert set(dev.tasks["pattern"]) == {"B", "C", "D"}
    assert len(dev.beliefs["prob"].iat[0]) == 6


def _corrupt(tmp_path, name: str, line: int, edit):
    """A copy of the dev folder whose file ``name`` has 1-based ``line`` passed through ``edit``."""
    root = tmp_path / "study"
    shutil.copytree(DEV, root)
    path = root / name
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    lines[line - 1] = edit(lines[line - 1])
    path.write_text("".join(lines), encoding="utf-8")
    return root


def _set_field(index: int, value: str):
    def edit(text: str) -> str:
        cells = text.rstrip("\n").split(",")
        cells[index] = value
        return ",".join(cells) + "\n"

    return edit


CORRUPTIONS = [
    # (file, line, edit, words the message must contain)
    ("human_actions.csv", 1, lambda s: s.replace("travel_distance", "travel"), ["header"]),
    ("estimates.csv", 1, lambda s: s.replace("p_f,p_e", "p_e,p_f"), ["header"]),
    ("robot_actions.csv", 17, _set_field(4, "soon"), ["t_decision", "not a number"]),
    ("human_actions.csv", 5, _set_field(4, "nan"), ["'t'", "finite"]),
    ("human_actions.csv", 9, _set_field(6, "Dance"), ["'type'", "Dance"]),
    ("robot_actions.csv", 3, _set_field(11, "Wave"), ["'type'", "Wave"]),
    ("robot_actions.csv", 4, _set_field(12, "20"), ["'subtask'", "outside"]),
    ("estimates.csv", 40, _set_field(2, "E"), ["'pattern'", "'E'"]),
    ("estimates.csv", 41, _set_field(6, "1.5"), ["'p_f'", "outside"]),
    ("tasks.csv", 3, _set_field(7, "June 1"), ["first_commit_date"]),
    ("participants.csv", 2, _set_field(8, "X"), ["interview_code"]),
    ("human_actions.csv", 6, lambda s: s.rstrip("\n") + ",extra\n", ["fields"]),
    ("beliefs.jsonl", 7, lambda s: s[:20] + "\n", ["invalid JSON"]),
    ("beliefs.jsonl", 2, lambda s: s.replace('"alpha_f"', '"alpha_x"'), ["alpha_x"]),
]


@needs_dev
@pytest.mark.parametrize("name,line,edit,words", CORRUPTIONS, ids=[f"{c[0]}:{c[1]}" for c in CORRUPTIONS])
def test_corrupted_copy_is_refused_with_file_and_line(tmp_path, name, line, edit, words):
    root = _corrupt(tmp_path, name, line, edit)
    with pytest.raises(StudyDataError) as err:
        load_study(root)
    msg = str(err.value)
    assert msg.startswith(f"{name} line {line}:"), msg
    for word in words:
        assert word in msg, msg


@needs_dev
def test_missing_file_is_refused(tmp_path):
    root = tmp_path / "study"
    shutil.copytree(DEV, root)
    (root / "robot_actions.csv").unlink()
    with pytest.raises(StudyDataError, match="robot_actions.csv: file not found"):
        load_study(root)


@needs_dev
def test_unknown_session_is_refused(tmp_path):
    root = _corrupt(tmp_path, "human_actions.csv", 2, _set_field(0, "99999"))
    with pytest.raises(StudyDataError, match=r"human_actions.csv line 2: session \(99999"):
        load_study(root)
