"""A study folder whose files fit their schema but are not the files they should be: a CSV cut at a
line boundary is refused by its integrity record, and sessions that do not reach the end of the task
are named and left out of the replay, never replayed as if whole."""

from __future__ import annotations

import json
import shutil

import pytest

from hrcsim import cli
from hrcsim.app import replay as app_replay
from hrcsim.userstudy import data, replay

DEV = data.default_study_dir() / "dev"
needs_dev = pytest.mark.skipif(not DEV.is_dir(), reason=f"study data not found at {DEV}")
CUT = 700  # lines kept of human_actions.csv (of 1245: the header and 1244 rows)


def truncated_copy(tmp_path, lines: int = CUT):
    """A copy of dev whose human_actions.csv is cut after ``lines`` lines (at a line boundary)."""
    root = tmp_path / "dev"
    shutil.copytree(DEV, root)
    root.chmod(0o755)  # the shared folder is read-only, and copytree copies its modes
    for f in root.iterdir():
        f.chmod(0o644)
    path = root / "human_actions.csv"
    text = path.read_text(encoding="utf-8").splitlines(keepends=True)
    path.write_text("".join(text[:lines]), encoding="utf-8")
    return root


def replay_exit(root, out) -> int:
    """``hrcsim replay data=root out=out effects=false``: its exit code as the CLI gives it."""
    try:
        cli._guarded(app_replay.run_replay, [f"data={root}", f"out={out}", "effects=false"])
    except SystemExit as exc:
        return int(exc.code)
    return 0


@needs_dev
def test_the_shipped_record_is_the_record_of_the_real_files():
    known = json.loads(data.KNOWN_RECORDS.read_text())
    assert known["format"] == data.INTEGRITY_FORMAT and {"dev"} <= set(known["sets"])
    assert known["sets"]["dev"] == data.integrity_record(DEV)["files"]
    assert known["sets"]["dev"]["human_actions.csv"]["rows"] == 1244
    checked = data.check_integrity(DEV)
    assert checked.verified and "'dev'" in checked.text()


@needs_dev
def test_a_csv_cut_at_a_line_boundary_is_refused_naming_the_file(tmp_path, capsys):
    root = truncated_copy(tmp_path)
    assert replay_exit(root, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert "human_actions.csv: 699 data rows, the record has 1244" in err and "'dev'" in err
    assert "SHA-256" in err and not (tmp_path / "out" / "replay.md").exists()
    with pytest.raises(data.StudyDataError, match="human_actions.csv: 699 data rows"):
        data.load_study(root)


@needs_dev
def test_sessions_that_do_not_reach_the_end_are_named_and_left_out(tmp_path, capsys):
    """The same cut, vouched for by a manifest.json of its own: the folder is read, but each session
    the cut reaches is named in the output and not replayed."""
    root = truncated_copy(tmp_path)
    data.write_integrity_record(root)
    frames = data.load_study(root)
    assert frames.integrity.verified and "manifest.json" in frames.integrity.text()
    incomplete = data.incomplete_sessions(frames)
    assert len(incomplete) == 30 and "tasks.csv n_human_actions says" in incomplete[(19888, 3)]
    assert "of 20 spots" in incomplete[(19888, 3)]
    assert replay_exit(root, tmp_path / "out") == 0
    out = capsys.readouterr().out
    assert "30 session(s) left out" in out and "replayed 39 sessions" in out and "19888/3" in out
    summary = replay.main_replay([f"data={root}", f"out={tmp_path / 'out'}", "effects=false"])
    assert summary["n_sessions"] == 39 and summary["n_left_out"] == 30 and "19888/3" in summary["left_out"]
    md = (tmp_path / "out" / "replay.md").read_text()
    assert "**30 session(s) left out**" in md and "19888/3" in md
    # A record that does not match its own files is refused too.
    (root / "tasks.csv").write_text((root / "tasks.csv").read_text() + (root / "tasks.csv").read_text().splitlines()[-1] + "\n")
    with pytest.raises(data.StudyDataError, match=r"manifest.json beside the files: tasks.csv: 70 data rows"):
        data.check_integrity(root)


@needs_dev
def test_the_real_sessions_are_all_complete():
    frames = data.load_study(DEV)
    assert data.incomplete_sessions(frames) == {}
