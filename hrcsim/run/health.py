"""The health of a finished run: what degraded it, said in the summary, in the manifest and by the exit code.

``assess`` reads the episode table of a run (every ``hrcsim run``, ``hrcsim study`` and so every sweep
cell) after it is written, and looks for the three ways a run can look fine and not be:

* **fallback plans** (``n_fallback_plans``): decisions for which CP-SAT gave no plan within its limits
  (the solver budget is too small, or every schedule was infeasible), so the robot took the greedy plan
  (a correction, else the shortest startable placement) and assigned nothing to the human. Any is warned
  about; a share of the run's decisions above ``solver.max_fallback_share`` (default 0: none) degrades it.
* **wall-clock-limited plans** (``n_wall_limited_plans``): a solve that the wall-clock backstop
  (``solver.time_limit_s``) stopped before the deterministic limit (``solver.deterministic_limit``). Such a
  plan depends on the machine's load, so the run may not repeat: any degrades it. (They are never cached,
  so they cannot pass to later rounds or cells: ``hrcsim.planning.pool``.)
* **episodes that did not end**: still running when their batch reached the round cap (status
  ``round_cap``, ``simulate.max_rounds``), or in any other status that is not final. Any degrades the run.
* **episodes that did not complete the task** (status ``timeout`` or ``stuck``): their counts and makespans
  stop at the cap. Any is warned about; a share above ``episode.max_unfinished_share`` (default 5 %)
  degrades the cell, so that a cell of timed-out episodes never reports its zeros as results.

A degraded run still writes its tables; the manifest records ``health`` (the counts, the problems and the
warnings) and, for a degraded run, the format ``hrcsim-cell/1+degraded`` instead of ``hrcsim-cell/1``
(and its config hash as ``degraded_config_hash``, ``config_hash`` null).
``manifest.verify`` accepts only the latter, so a sweep does not count a degraded cell as done (it is
recomputed when the sweep is run again) and ``hrcsim report`` leaves it out, naming why
(``degraded_reason``). Then ``DegradedRun`` is raised: a ``UserError``, so the CLI prints what degraded
the run and exits with code 2, as for any other mistake in what was asked (in a sweep, at that cell).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from hrcsim.errors import UserError
from hrcsim.run import manifest
from hrcsim.run.metrics import FINAL_STATUSES, STATUS_ROUND_CAP

UNFINISHED = ("timeout", "stuck")  # final statuses of an episode whose task was not completed
UNFINISHED_KEY = "episode.max_unfinished_share"

DEGRADED_FORMAT = manifest.FORMAT + manifest.DEGRADED_SUFFIX  # the format of a degraded cell's manifest: verify refuses it
SHARE_KEY = "solver.max_fallback_share"


# What degrades a run (its results are written, marked, left out of reports, exit 2), with the key that
# moves the limit; docs/inputs.md lists them.
CONDITIONS = (
    ("decisions that got the greedy fallback plan, above the allowed share", SHARE_KEY),
    ("plans cut short by the wall-clock backstop, any", "solver.time_limit_s"),
    ("episodes still running at the round cap, any", "episode.max_events"),
    ("episodes that did not complete the task (timeout, stuck), above the allowed share",
     "episode.max_unfinished_share"),
    ("episodes in a status that is not final, any", "-"),
)


class DegradedRun(UserError):
    """A run that finished and wrote its results, but degraded (fallback plans past the allowed share,
    wall-clock-limited plans, episodes that did not end)."""


def allowed_share(cfg) -> float:
    """``solver.max_fallback_share``, checked (a ``ConfigError`` when not in [0, 1])."""
    from hrcsim import validate

    v = cfg.solver.max_fallback_share
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and 0.0 <= v <= 1.0
    if not ok:
        raise validate.ConfigError(f"invalid configuration:\n  {SHARE_KEY}={v!r}: must be a share in [0, 1] "
                                   "(0: no decision may get the greedy fallback plan, 1: any may)")
    return float(v)


def _pct(k: int, n: int) -> str:
    return f"{100.0 * k / n:.1f}%" if n else "—"


@dataclass
class Health:
    """What a run's episode table says about how it ran."""

    episodes: int
    decisions: int
    fallback_plans: int
    wall_limited_plans: int
    statuses: dict  # status -> episodes
    max_fallback_share: float
    problems: list = field(default_factory=list)  # each degrades the run
    warnings: list = field(default_factory=list)  # said, but the run stands

    @property
    def degraded(self) -> bool:
        return bool(self.problems)

    @property
    def round_capped(self) -> int:
        return int(self.statuses.get(STATUS_ROUND_CAP, 0))

    def counts(self) -> str:
        return (f"{self.decisions} decisions, {self.fallback_plans} greedy fallback plans "
                f"({_pct(self.fallback_plans, self.decisions)}, allowed {100 * self.max_fallback_share:g}%), "
                f"{self.wall_limited_plans} plans cut short by the wall clock, "
                f"{self.round_capped} episodes at the round cap")

    def lines(self) -> list[str]:
        """The lines of the summary: the counts, then a line per problem and per warning."""
        head = "health: " + ("DEGRADED" if self.degraded else "ok") + f" ({self.counts()})"
        return ([head] + [f"DEGRADED: {p}" for p in self.problems] + [f"WARNING: {w}" for w in self.warnings])

    def record(self) -> dict:
        """The manifest's ``health`` entry."""
        return {"status": "degraded" if self.degraded else "ok", "episodes": self.episodes,
                "decisions": self.decisions, "fallback_plans": self.fallback_plans,
                "fallback_share": (self.fallback_plans / self.decisions) if self.decisions else 0.0,
                "max_fallback_share": self.max_fallback_share, "wall_limited_plans": self.wall_limited_plans,
                "round_capped_episodes": self.round_capped, "statuses": dict(self.statuses),
                "problems": list(self.problems), "warnings": list(self.warnings)}

    def manifest_extra(self, cfg_dict: dict | None = None) -> dict:
        """What ``manifest.write(..., extra=...)`` adds: the record; when degraded, the degraded format, and
        the config hash moved to ``degraded_config_hash`` (``config_hash`` null), so that no reader that
        matches hashes (a sweep's progress line) takes the folder for a finished cell of its config."""
        if not self.degraded:
            return {"health": self.record()}
        return {"health": self.record(), "format": DEGRADED_FORMAT, "config_hash": None,
                "degraded_config_hash": manifest.config_hash(cfg_dict) if cfg_dict is not None else None}

    def raise_if_degraded(self, what: str, out, with_manifest: bool = True) -> None:
        """``DegradedRun`` naming every problem, once the results are written."""
        if not self.degraded:
            return
        tail = (f"; its results are written to {out}, and its manifest.json marks them degraded (a sweep "
                "recomputes the cell when run again, hrcsim report leaves it out)" if with_manifest
                else f"; its results are written to {out}")
        raise DegradedRun(f"{what}: degraded run: " + "; ".join(self.problems) + tail)


def assess(cfg, episodes, unfinished: bool = True) -> Health:
    """The health of a run from its episode table (``n_decisions``, ``n_fallback_plans``,
    ``n_wall_limited_plans``, ``status``) and its config (``solver.*``, ``episode.*``); ``unfinished``:
    whether the share of timed-out and stuck episodes is judged here (a study judges it per cell)."""
    share = allowed_share(cfg)

    def total(col) -> int:
        return int(episodes[col].sum()) if col in episodes else 0

    n_dec, n_fb, n_wall = total("n_decisions"), total("n_fallback_plans"), total("n_wall_limited_plans")
    statuses = {str(k): int(v) for k, v in episodes["status"].value_counts().items()} if len(episodes) else {}
    h = Health(len(episodes), n_dec, n_fb, n_wall, statuses, share)
    sv = cfg.solver
    budget = (f"solver.deterministic_limit={getattr(sv, 'deterministic_limit', None)}, "
              f"solver.time_limit_s={getattr(sv, 'time_limit_s', None)}, solver.max_retries={sv.max_retries}")
    if n_fb:
        text = (f"{n_fb} of {n_dec} decisions ({_pct(n_fb, n_dec)}) got the greedy fallback plan, not a CP-SAT "
                f"plan ({budget}): those decisions assign nothing to the human")
        if n_dec and n_fb / n_dec > share:
            h.problems.append(text + f"; more than {SHARE_KEY}={share:g} allows (give the solver more budget, "
                              f"or set {SHARE_KEY} to accept them)")
        else:
            h.warnings.append(text + f" (accepted: {SHARE_KEY}={share:g})")
    if n_wall:
        h.problems.append(f"{n_wall} plans were cut short by the wall-clock backstop (solver.time_limit_s="
                          f"{getattr(sv, 'time_limit_s', None)}) before the deterministic limit (solver."
                          f"deterministic_limit={getattr(sv, 'deterministic_limit', None)}): they depend on this "
                          "machine's load, so the run may not repeat (raise solver.time_limit_s, or lower "
                          "solver.deterministic_limit, and run again)")
    if h.round_capped:
        h.problems.append(f"{h.round_capped} of {len(episodes)} episodes were still running when their batch "
                          f"reached the round cap ({int(cfg.episode.max_events)} rounds, episode.max_events) and "
                          f"end with status {STATUS_ROUND_CAP!r} (raise episode.max_events)")
    unfinished = {s: statuses[s] for s in UNFINISHED if statuses.get(s)} if unfinished else {}
    if unfinished:
        n_un, limit = sum(unfinished.values()), float(cfg.episode.max_unfinished_share)
        text = (f"{n_un} of {len(episodes)} episodes ({_pct(n_un, len(episodes))}) did not complete the task ("
                + ", ".join(f"{s}={n}" for s, n in unfinished.items()) + "): their counts and makespans stop "
                f"where the episode did (episode.timeout_s={cfg.episode.timeout_s:g})")
        if n_un / len(episodes) > limit:
            h.problems.append(text + f"; more than {UNFINISHED_KEY}={limit:g} allows, so the means do not describe "
                              f"finished tasks (raise episode.timeout_s, or set {UNFINISHED_KEY} to accept them)")
        else:
            h.warnings.append(text + f" (accepted: {UNFINISHED_KEY}={limit:g})")
    other = {s: n for s, n in statuses.items() if s not in FINAL_STATUSES}
    if other:
        h.problems.append(f"{sum(other.values())} episodes ended in a status that is not final ("
                          + ", ".join(f"{s}={n}" for s, n in other.items()) + ")")
    return h


def fallback_note(pool: dict) -> str:
    """`` (N by the greedy fallback)`` after the count of solved decisions, when any fell back."""
    n = int((pool.get("statuses") or {}).get("fallback", 0))
    return f" ({n} of them by the greedy fallback)" if n else ""


def degraded_reason(cell_dir) -> str | None:
    """Why a cell folder whose manifest marks it degraded is not a finished cell; None when it is not marked."""
    try:
        m = json.loads((Path(cell_dir) / manifest.NAME).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(m, dict) or m.get("format") != DEGRADED_FORMAT:
        return None
    problems = (m.get("health") or {}).get("problems") or []
    return "degraded run: " + ("; ".join(problems) if problems else "see its manifest.json")
