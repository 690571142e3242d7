"""The commands that the README and docs/ show: each one's config composes and validates as written.

A documented key that was renamed, a value no longer allowed, a sweep file that moved: the page
is wrong, and this test says which line. The commands are read from the pages' code blocks;
lines with placeholders (``[overrides]``, ``...``, shell variables, continuations) and sweeps of a
user's own file (not under ``sweeps/``) are left out.
``run``, ``study`` and ``render`` are checked as the CLI checks them before Hydra starts
(``configs.precheck``); ``sweep`` is planned as ``--dry-run`` plans it, every cell checked.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from hrcsim import config
from hrcsim.app import configs
from hrcsim.paper import sweep

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
CHECKED = ("run", "study", "render", "sweep")
PLACEHOLDER = re.compile(r"\[|\.\.\.|\$|\\$|<|DIR\b|FILE\b")


def documented_commands() -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        for block in re.findall(r"```[a-z]*\n(.*?)```", page.read_text(), re.S):
            for line in block.splitlines():
                cmd = line.split("#", 1)[0].strip()
                m = re.match(r"hrcsim (\w+)\b", cmd)
                users_file = m and m.group(1) == "sweep" and not cmd.split()[2].startswith("sweeps/")
                if m and m.group(1) in CHECKED and not PLACEHOLDER.search(cmd) and not users_file:
                    out.append((page.name, cmd))
    return out


COMMANDS = documented_commands()


def test_the_pages_show_commands_of_every_checked_kind():
    assert {shlex.split(c)[1] for _, c in COMMANDS} == set(CHECKED)


@pytest.mark.parametrize("page, cmd", COMMANDS, ids=[f"{p}:{c[:60]}" for p, c in COMMANDS])
def test_a_documented_command_validates(page, cmd):
    config.register()
    words = shlex.split(cmd)[1:]
    sub, args = words[0], [a for a in words[1:] if a not in ("--trust", "--dry-run")]
    if sub == "sweep":
        spec_file, overrides = REPO / args[0], args[1:]
        assert spec_file.exists(), f"{page}: {cmd}: no sweep file {args[0]}"
        _, cells, _ = sweep.plan(sweep.load_spec(spec_file, trusted=True), overrides)
        assert cells, f"{page}: {cmd}: no cell"
        return
    multirun = "-m" in args or "--multirun" in args
    overrides = [a for a in args if not a.startswith("-")]
    if "--help" in args:
        return
    assert configs.precheck(overrides, multirun) >= 1


SWEEP_FILES = sorted((REPO / "sweeps").glob("*.yaml"))


@pytest.mark.parametrize("path", SWEEP_FILES, ids=[p.stem for p in SWEEP_FILES])
def test_every_shipped_sweep_plans_and_its_header_runs_itself(path):
    """A sweep file's cells plan (each checked), and the command in its header names that file."""
    config.register()
    _, cells, _ = sweep.plan(sweep.load_spec(path, trusted=True), ["n_humans=3"])
    assert cells
    assert f"hrcsim sweep sweeps/{path.name}" in path.read_text(), path.name
