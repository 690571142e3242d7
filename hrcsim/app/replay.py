"""``hrcsim replay data=PATH out=PATH``: the real study sessions through the estimator."""

from __future__ import annotations

from hrcsim.errors import UserError
from hrcsim.userstudy import replay as study_replay


def run_replay(args: list[str]) -> dict:
    try:
        return study_replay.main_replay(args)
    except UserError:
        raise
    except (ValueError, FileNotFoundError) as exc:  # the replay's own argument and file checks
        raise UserError(str(exc)) from None
