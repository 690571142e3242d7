"""Replay of the real study sessions through hrcsim's estimator.

Each session's logged human events are turned into the observations the
study robot could have formed, fed in time order into ``hrcsim.model.estimator``
configured as the study robot was, and the replayed p_f / p_e are compared
with the logged ones at every logged estimate row. ``docs/replay.md`` says
what each reconstruction rule is, why, and how much it matters.

What the logs allow (study/README.md): human events carry a type and a time
but no subtask; robot entries carry a subtask and the start of the planning
iteration that produced them; one estimate row is logged per planning
iteration, at its start, after that iteration's belief updates. The study
robot keeps its pending assignments as lists of subtasks; since the human's
subtasks are unknown, the replay keeps them as counts (and an ordered list of
the human's assignments to the robot, to say which one a cancellation hit).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np
import pandas as pd

from hrcsim.userstudy.oep import oep
from hrcsim.userstudy.data import StudyDataError, StudyFrames, incomplete_sessions, load_study
from hrcsim.model.estimator import follow_class, follow_observed
from hrcsim.model.task import F_ASSIGN, F_FOLLOW, F_OTHER

# ---------------------------------------------------------------------------
# The study robot's estimator (study/README.md §5 "How the beliefs were updated").

STUDY_GRID_F = 6  # alpha_f grid [0, 0.2, ..., 1] in every logged distribution
STUDY_GRID_E = 11  # alpha_e grid [0, 0.1, ..., 1]
STUDY_PRIOR_F = 0.7  # Binomial(5, 0.7) over the alpha_f grid index
STUDY_PRIOR_E = 0.1  # Binomial(10, 0.1) over the alpha_e grid index
STUDY_WINDOW = 3
STUDY_LEAD_WEIGHT = 10.0
STUDY_EPS = 1e-3
STUDY_EMPTY_LEAD = 0.95  # planner.py from 2023-06-01 on
STUDY_EMPTY_LEAD_EARLY = 0.9  # sessions run before that change
STUDY_CHANGE_DATE = "2023-06-01"  # planner.py's last change (README §5)
# Skew-normal kernel of alpha_e (README §5, the paper's belief updates (§IV-B)).
STUDY_SN_SCALE = 0.1
STUDY_SN_SHAPE = 0.1
STUDY_SN_LOC_CAP = 1.1
# The study robot integrated the kernel with the trapezoid rule on a 0.001
# grid over each closed cell [w_i, w_i+1] (so neighbouring cells share an
# end point) and never normalised the rows.
STUDY_TRAPZ_STEP = 1e-3
STUDY_TOP_EDGE = 2.0  # upper end of the last cell

# Human event types (study/README.md §6).
H_SELF = "Human"
H_ASSIGN = "Assigned_to_Robot"
H_FOLLOW = "Assigned_to_Human"
H_CANCEL = "Cancel_Assign"
H_WRONG_ASSIGN = "Reject"
H_WRONG_PLACE = "Return"
H_WRONG_REMOVE = "Wrong_Return"
H_SELF_CORRECT = "Correct_Return"
# Types the study robot's human thread appends to its list of done actions;
# a cancellation only removes the assignment.
DONE_TYPES = (H_SELF, H_ASSIGN, H_FOLLOW, H_WRONG_ASSIGN, H_WRONG_PLACE, H_WRONG_REMOVE, H_SELF_CORRECT)
R_ASSIGN_HUMAN = "Assigned_to_Human"
R_DO_ASSIGNED = "Assigned_to_Robot"
R_TAKE_BACK = "Human_by_Robot"
R_REJECT = "Reject"
R_RETURN = "Return"
R_SELF = "Robot"
# The human's logged round-trip distance for a block of each color (README §3).
HUMAN_TRIP = {"green": 7.0, "orange": 7.0, "pink": 17.0, "blue": 17.0}

# A session whose every replayed mean is within this of the log counts as
# reproduced exactly (the estimator runs in float32: about 1e-7 of rounding).
EXACT_TOL = 1e-5
# Logged alpha_f distributions share their time stamp with an estimate row;
# this absorbs the text round trip of the two copies.
TIME_MATCH_TOL = 1e-9

INTERVIEW_ORDER = ("L", "CL", "CF", "F")  # expected increase of oep with following preference
INTERVIEW_GROUPS = ("L", "CL", "CF", "F", "NC", "NF")


@dataclass(frozen=True)
class ReplayRules:
    """How the logged events become observations. Defaults: the study robot's code."""

    # "robot_step": events are observed at the first planning iteration that
    # starts after them, all of them, in order; "event_time": each is
    # observed when it happens, with the pending state of that moment.
    apply_at: str = "robot_step"
    # "consume": the per-event pending test of robot.py from 2023-06-05 on
    # (assignments the earlier events of the same step used up no longer
    # count; wrong assignments count as pending and as leading);
    # "batch": the earlier test (one gate per step; wrong assignments neither
    # pending nor leading).
    pending_test: str = "consume"
    # Which of the events between two planning iterations are used: "all" (in
    # order) or "last" (only the newest one).
    batch_events: str = "all"
    # Events logged up to this many seconds after an iteration's start are
    # still seen by it (the robot reads its event list just after starting).
    lag_s: float = 0.0
    # Empty-window likelihood of an assignment: "date" uses
    # STUDY_EMPTY_LEAD_EARLY for sessions first committed before
    # ``change_date`` (an upper bound on the session date); or a fixed number.
    empty_lead: str | float = "date"
    change_date: str = STUDY_CHANGE_DATE
    # Which pending assignment a cancellation removes: "latest" or "oldest".
    cancel_target: str = "latest"
    # A cancellation as a following observation: "none", "other" (F3) or "assign" (F1).
    cancel_follow: str = "none"
    # alpha_e: when a wrong placement / wrong assignment is seen: "human_event"
    # (with the step after the human event) or "robot_correction" (with the step
    # after the robot's Return / Reject).
    error_time: str = "human_event"
    # alpha_e class of a human removing a correct block: "wrong" or "skip".
    wrong_remove: str = "wrong"
    # alpha_e class of a self-correction: "correct" or "skip".
    self_correct: str = "correct"
    # alpha_e class of the human's next own placement of the same distance
    # class after it removed a correct block (the redo of that spot): "wrong"
    # (the robot still lists the spot as a human error) or "correct".
    redo_after_remove: str = "wrong"
    # The session's last human event, when it is an own placement made after
    # the robot's last action had ended: "drop" (the robot never read it: with
    # only the human's own subtask left, the tablet stayed enabled while the
    # robot planned) or "keep".
    final_self_event: str = "drop"
    # alpha_e kernel: "study" (the study robot's trapezoid kernel) or "hrcsim"
    # (hrcsim's exact cell integrals, rows normalised or not).
    transition: str = "study"
    normalise_transition: bool = False


DEFAULT_RULES = ReplayRules()

# One alternative per ambiguous rule, for the effect table of the report.
RULE_VARIANTS: dict[str, ReplayRules] = {
    "default": DEFAULT_RULES,
    "apply_at=event_time": dataclasses.replace(DEFAULT_RULES, apply_at="event_time"),
    "pending_test=batch": dataclasses.replace(DEFAULT_RULES, pending_test="batch"),
    "batch_events=last": dataclasses.replace(DEFAULT_RULES, batch_events="last"),
    "lag_s=0.05": dataclasses.replace(DEFAULT_RULES, lag_s=0.05),
    "empty_lead=0.95": dataclasses.replace(DEFAULT_RULES, empty_lead=STUDY_EMPTY_LEAD),
    "empty_lead=0.9": dataclasses.replace(DEFAULT_RULES, empty_lead=STUDY_EMPTY_LEAD_EARLY),
    "change_date=2023-06-02": dataclasses.replace(DEFAULT_RULES, change_date="2023-06-02"),
    "cancel_target=oldest": dataclasses.replace(DEFAULT_RULES, cancel_target="oldest"),
    "cancel_follow=other": dataclasses.replace(DEFAULT_RULES, cancel_follow="other"),
    "cancel_follow=assign": dataclasses.replace(DEFAULT_RULES, cancel_follow="assign"),
    "error_time=robot_correction": dataclasses.replace(DEFAULT_RULES, error_time="robot_correction"),
    "wrong_remove=skip": dataclasses.replace(DEFAULT_RULES, wrong_remove="skip"),
    "self_correct=skip": dataclasses.replace(DEFAULT_RULES, self_correct="skip"),
    "redo_after_remove=correct": dataclasses.replace(DEFAULT_RULES, redo_after_remove="correct"),
    "final_self_event=keep": dataclasses.replace(DEFAULT_RULES, final_self_event="keep"),
    "transition=hrcsim": dataclasses.replace(DEFAULT_RULES, transition="hrcsim", normalise_transition=False),
    "transition=hrcsim_normalised": dataclasses.replace(
        DEFAULT_RULES, transition="hrcsim", normalise_transition=True
    ),
}


def _check_rules(rules: ReplayRules) -> None:
    allowed = {
        "apply_at": ("robot_step", "event_time"),
        "pending_test": ("consume", "batch"),
        "cancel_target": ("latest", "oldest"),
        "cancel_follow": ("none", "other", "assign"),
        "error_time": ("human_event", "robot_correction"),
        "wrong_remove": ("wrong", "skip"),
        "self_correct": ("correct", "skip"),
        "transition": ("study", "hrcsim"),
        "redo_after_remove": ("wrong", "correct"),
        "batch_events": ("all", "last"),
        "final_self_event": ("drop", "keep"),
    }
    for name, values in allowed.items():
        if getattr(rules, name) not in values:
            raise ValueError(f"rule {name}={getattr(rules, name)!r} is not one of {values}")
    if isinstance(rules.empty_lead, str) and rules.empty_lead != "date":
        raise ValueError(f"rule empty_lead must be 'date' or a number, got {rules.empty_lead!r}")
    if rules.lag_s < 0:
        raise ValueError("rule lag_s must be >= 0")


# ---------------------------------------------------------------------------
# Estimator configuration


def study_transition(grid: np.ndarray) -> np.ndarray:
    """The study robot's alpha_e kernel T[y, y'] after a wrong action (float64).

    Same skew-normal rows as hrcsim's ``transition_matrix``, but each cell is
    integrated by the trapezoid rule on a STUDY_TRAPZ_STEP lattice that
    includes both cell ends, and the rows are not normalised.
    """
    from scipy import stats

    grid = np.asarray(grid, dtype=np.float64)
    edges = np.append(grid, STUDY_TOP_EDGE)
    upper = np.append(grid[1:], STUDY_TOP_EDGE)  # the next point up; the top row uses the cap
    loc = np.minimum(STUDY_SN_LOC_CAP, upper)
    t = np.empty((grid.size, grid.size))
    for j in range(grid.size):
        x = np.arange(edges[j], edges[j + 1] + STUDY_TRAPZ_STEP, STUDY_TRAPZ_STEP)
        dens = stats.skewnorm.pdf(x[None, :], STUDY_SN_SHAPE, loc=loc[:, None], scale=STUDY_SN_SCALE)
        t[:, j] = np.trapezoid(dens, x, axis=1)
    return t


def study_estimator_config(empty_lead: float = STUDY_EMPTY_LEAD, normalise: bool = False):
    """hrcsim's EstimatorConfig with the study robot's constants."""
    from hrcsim.config import EstimatorConfig

    return EstimatorConfig(
        grid_f=STUDY_GRID_F,
        grid_e=STUDY_GRID_E,
        prior_f=STUDY_PRIOR_F,
        prior_e=STUDY_PRIOR_E,
        window=STUDY_WINDOW,
        lead_weight=STUDY_LEAD_WEIGHT,
        eps=STUDY_EPS,
        empty_lead=empty_lead,
        sn_scale=STUDY_SN_SCALE,
        sn_shape=STUDY_SN_SHAPE,
        sn_loc_cap=STUDY_SN_LOC_CAP,
        normalise_transition=normalise,
    )


def study_params(empty_lead: float, rules: ReplayRules):
    """EstimatorParams of the study robot, with the kernel the rules ask for."""
    import jax.numpy as jnp

    from hrcsim.model import estimator as est

    params = est.make_params(study_estimator_config(empty_lead, rules.normalise_transition))
    if rules.transition == "study":
        # A float64 grid: the kernel's lattice end points are sensitive to rounding.
        t = study_transition(est.unit_grid(STUDY_GRID_E))
        params = params._replace(
            t_wrong=jnp.asarray(t, dtype=params.t_wrong.dtype),
            t_correct=jnp.asarray(t[::-1, ::-1].copy(), dtype=params.t_correct.dtype),
        )
    return params


def session_empty_lead(first_commit_date: str, rules: ReplayRules) -> float:
    if rules.empty_lead == "date":
        return STUDY_EMPTY_LEAD_EARLY if first_commit_date < rules.change_date else STUDY_EMPTY_LEAD
    return float(rules.empty_lead)


# ---------------------------------------------------------------------------
# Reconstruction of the observations


@dataclass
class Session:
    """One session's logs, each sorted in logging order."""

    id: int
    task: int
    pattern: str
    first_commit_date: str
    interview_code: str
    est_t: np.ndarray
    est_t_norm: np.ndarray
    est_p_f: np.ndarray
    est_p_e: np.ndarray
    est_repeat: np.ndarray
    human_t: np.ndarray
    human_type: list[str]
    human_dist: np.ndarray  # logged travel distance (color class of the block)
    robot_t: np.ndarray  # t_decision
    robot_end: np.ndarray  # t_end
    robot_type: list[str]
    robot_color: list[str]
    belief_t: np.ndarray  # logged alpha_f distributions
    belief_prob: np.ndarray  # (n, Gf)


def sessions_of(frames: StudyFrames) -> list[Session]:
    """Split the study tables into Session records, in tasks.csv order."""
    codes = dict(zip(frames.participants["id"], frames.participants["interview_code"]))
    groups = {
        name: dict(tuple(df.groupby(["id", "task"], sort=False)))
        for name, df in (
            ("est", frames.estimates),
            ("hum", frames.human_actions),
            ("rob", frames.robot_actions),
            ("bel", frames.beliefs[frames.beliefs["variable"] == "alpha_f"]),
        )
    }
    empty = {k: v.iloc[:0] for k, v in (
        ("est", frames.estimates), ("hum", frames.human_actions),
        ("rob", frames.robot_actions), ("bel", frames.beliefs),
    )}
    out = []
    for row in frames.tasks.itertuples(index=False):
        key = (row.id, row.task)
        e, h, r, b = (groups[n].get(key, empty[n]) for n in ("est", "hum", "rob", "bel"))
        e, h, r = (df.sort_values("seq", kind="stable") for df in (e, h, r))
        b = b.sort_values("t", kind="stable")
        out.append(Session(
            id=int(row.id), task=int(row.task), pattern=row.pattern,
            first_commit_date=row.first_commit_date, interview_code=codes.get(row.id, ""),
            est_t=e["t"].to_numpy(float), est_t_norm=e["t_norm"].to_numpy(float),
            est_p_f=e["p_f"].to_numpy(float), est_p_e=e["p_e"].to_numpy(float),
            est_repeat=e["repeat_of_prev"].to_numpy(int),
            human_t=h["t"].to_numpy(float), human_type=list(h["type"]),
            human_dist=h["travel_distance"].to_numpy(float),
            robot_t=r["t_decision"].to_numpy(float), robot_end=r["t_end"].to_numpy(float),
            robot_type=list(r["type"]),
            robot_color=list(r["spot_color"]),
            belief_t=b["t"].to_numpy(float),
            belief_prob=np.array(list(b["prob"]), dtype=float).reshape(len(b), -1),
        ))
    return out


@dataclass
class Step:
    """Observations applied before the estimate row ``row`` was logged, in order."""

    row: int
    follow: list[int] = field(default_factory=list)  # F_* codes
    error: list[bool] = field(default_factory=list)  # True = wrong


@dataclass
class _Pending:
    """What the study robot counts as pending, kept as counts (subtasks unknown)."""

    to_human: int = 0  # robot assignments the human has not done and the robot not taken back
    snapshot: int = 0  # robot.py's copy of to_human, refreshed at its own moments
    to_robot: list = field(default_factory=list)  # ids of the human's correct assignments, oldest first
    wrong: int = 0  # wrong-color assignments the robot has not rejected yet


def _error_class(kind: str, rules: ReplayRules) -> bool | None:
    """alpha_e observation of a human event: True wrong, False correct, None none."""
    if kind in (H_SELF, H_ASSIGN):
        return False
    if kind in (H_WRONG_PLACE, H_WRONG_ASSIGN):
        return True
    if kind == H_WRONG_REMOVE:
        return True if rules.wrong_remove == "wrong" else None
    if kind == H_SELF_CORRECT:
        return False if rules.self_correct == "correct" else None
    return None  # robot-assigned completions and cancellations are not judged


def _apply_human(p: _Pending, kind: str, idx: int, rules: ReplayRules) -> int | None:
    """State change of one human event at its own time; returns a cancelled assignment id."""
    if kind == H_ASSIGN:
        p.to_robot.append(idx)
    elif kind == H_WRONG_ASSIGN:
        p.wrong += 1
    elif kind == H_FOLLOW:
        p.to_human = max(0, p.to_human - 1)
    elif kind == H_CANCEL and p.to_robot:
        return p.to_robot.pop(-1 if rules.cancel_target == "latest" else 0)
    return None


def _apply_robot(p: _Pending, kind: str) -> None:
    """State change of one robot entry (made after its iteration's updates)."""
    if kind == R_ASSIGN_HUMAN:
        p.to_human += 1
        p.snapshot = p.to_human
    elif kind == R_DO_ASSIGNED and p.to_robot:
        p.to_robot.pop(0)
    elif kind == R_TAKE_BACK:
        p.to_human = max(0, p.to_human - 1)
    elif kind == R_REJECT:
        p.wrong = max(0, p.wrong - 1)


def _cancel_code(rules: ReplayRules) -> int | None:
    return {"none": None, "other": F_OTHER, "assign": F_ASSIGN}[rules.cancel_follow]


def _classify_step(p: _Pending, batch: list[tuple[int, str]], cancelled: set, rules: ReplayRules) -> list[int]:
    """Following observations of one planning step's new events (robot.py's loop)."""
    done = [(i, k) for i, k in batch if k in DONE_TYPES]
    snapshot, to_robot, wrong = p.snapshot, [x for x in p.to_robot], p.wrong
    codes: list[int] = []
    if rules.pending_test == "batch":
        if snapshot or to_robot:
            for i, kind in done:
                if kind == H_FOLLOW:
                    codes.append(F_FOLLOW)
                elif kind == H_ASSIGN and i not in cancelled:
                    codes.append(F_ASSIGN)
                else:
                    codes.append(F_OTHER)
    else:
        for i, kind in done:
            # The study robot's own bookkeeping: its pending lists already hold this step's
            # assignments (so a new assignment counts by itself, as follow_observed says), and a
            # cancelled one is gone from them before the step is read.
            if not (snapshot or to_robot or wrong):
                continue
            if kind == H_FOLLOW and snapshot:
                snapshot -= 1
                codes.append(F_FOLLOW)
            elif kind == H_ASSIGN and i in to_robot:
                to_robot.remove(i)
                codes.append(F_ASSIGN)
            elif kind == H_WRONG_ASSIGN and wrong:
                wrong -= 1
                codes.append(F_ASSIGN)
            else:
                codes.append(F_OTHER)
    extra = _cancel_code(rules)
    if extra is not None:
        codes += [extra for _, k in batch if k == H_CANCEL]
    if done:
        p.snapshot = p.to_human
    return codes


def _follow_code(kind: str) -> int:
    """The following class of a logged human event (0: none), by the rule the engine uses."""
    if kind not in DONE_TYPES:
        return 0
    return int(follow_class(kind == H_FOLLOW, kind in (H_ASSIGN, H_WRONG_ASSIGN)))


def _row_of(times: np.ndarray, t: float, lag: float) -> int:
    """Index of the first estimate row whose iteration sees an event at ``t``."""
    return int(np.searchsorted(times, t - lag, side="left"))


class _ErrorBook:
    """alpha_e classes of the human events, with the robot's by-subtask quirks."""

    def __init__(self, rules: ReplayRules):
        self.rules = rules
        self.removed: list[float] = []  # distance classes of spots emptied by Wrong_Return

    def human(self, kind: str, dist: float) -> bool | None:
        rules = self.rules
        if rules.error_time == "robot_correction" and kind in (H_WRONG_PLACE, H_WRONG_ASSIGN):
            return None  # seen later, with the robot's correction
        cls = _error_class(kind, rules)
        if kind == H_WRONG_REMOVE and cls is not None:
            self.removed.append(dist)
        elif kind == H_SELF and dist in self.removed:
            # Taken as the redo of the emptied spot, which the robot still lists as an error.
            self.removed.remove(dist)
            cls = True if rules.redo_after_remove == "wrong" else cls
        return cls

    def robot(self, kind: str, color: str) -> None:
        """A robot placement or assignment of an emptied spot clears it from the robot's list."""
        trip = HUMAN_TRIP.get(color)
        if kind in (R_SELF, R_DO_ASSIGNED, R_ASSIGN_HUMAN) and trip in self.removed:
            self.removed.remove(trip)


def _unseen_events(s: Session, rules: ReplayRules) -> set[int]:
    """Human events the study robot never read (see ``final_self_event``)."""
    if rules.final_self_event != "drop" or not s.human_type:
        return set()
    last = len(s.human_type) - 1
    # The robot had finished its last action: its loop was spinning idle.
    after_robot = not len(s.robot_end) or s.human_t[last] > s.robot_end.max()
    return {last} if (s.human_type[last] == H_SELF and after_robot) else set()


def build_steps(s: Session, rules: ReplayRules = DEFAULT_RULES) -> list[Step]:
    """The observations of one session, grouped by the estimate row they precede."""
    _check_rules(rules)
    n_rows = len(s.est_t)
    steps = {k: Step(k) for k in range(n_rows)}
    # Row 0 is the prior; an event is seen by the first iteration starting after it.
    h_rows = [max(1, _row_of(s.est_t, t, rules.lag_s)) for t in s.human_t]
    # Events after the last row were never read.
    unseen = _unseen_events(s, rules) | {i for i, row in enumerate(h_rows) if row >= n_rows}
    # Robot entries act after their own iteration's update, i.e. just after row k is logged.
    r_rows = [int(np.searchsorted(s.est_t, t, side="left")) for t in s.robot_t]
    p = _Pending()
    book = _ErrorBook(rules)

    def robot_acts(kind: str, color: str, row: int) -> None:
        _apply_robot(p, kind)
        book.robot(kind, color)
        if rules.error_time == "robot_correction" and kind in (R_RETURN, R_REJECT) and row < n_rows:
            steps[row].error.append(True)

    if rules.apply_at == "robot_step":
        by_row: dict[int, list[tuple[int, str]]] = {}
        for i, (row, kind) in enumerate(zip(h_rows, s.human_type)):
            if i not in unseen:
                by_row.setdefault(row, []).append((i, kind))
        robot_by_row: dict[int, list[tuple[str, str]]] = {}
        for row, kind, color in zip(r_rows, s.robot_type, s.robot_color):
            robot_by_row.setdefault(row, []).append((kind, color))
        for k in range(n_rows):
            batch = by_row.get(k, [])
            if rules.batch_events == "last":
                batch = batch[-1:]
            cancelled = set()
            for i, kind in batch:
                hit = _apply_human(p, kind, i, rules)
                if hit is not None:
                    cancelled.add(hit)
            # A Return followed by its own correction in the same step is no
            # longer in the robot's list of wrong actions when it is read.
            n_fix = sum(kind == H_SELF_CORRECT for _, kind in batch)
            for i, kind in batch:
                cls = book.human(kind, s.human_dist[i])
                if kind == H_WRONG_PLACE and n_fix and rules.self_correct == "correct":
                    n_fix -= 1
                    cls = False
                if cls is not None:
                    steps[k].error.append(cls)
            steps[k].follow += _classify_step(p, batch, cancelled, rules)
            for kind, color in robot_by_row.get(k, []):
                robot_acts(kind, color, k + 1)
    else:  # event_time: one merged timeline, robot entries first on ties
        events = [(t, 1, i) for i, t in enumerate(s.human_t) if i not in unseen]
        events += [(t, 0, i) for i, t in enumerate(s.robot_t)]
        for t, who, i in sorted(events):
            if who == 0:
                robot_acts(s.robot_type[i], s.robot_color[i], _row_of(s.est_t, t, 0.0) + 1)
                p.snapshot = p.to_human
                continue
            kind, row = s.human_type[i], h_rows[i]
            pending_before = p.to_human or p.to_robot or p.wrong
            _apply_human(p, kind, i, rules)
            p.snapshot = p.to_human
            cls = book.human(kind, s.human_dist[i])
            if cls is not None:
                steps[row].error.append(cls)
            code = _follow_code(kind)
            if code and follow_observed(code, bool(pending_before)):
                steps[row].follow.append(code)
            elif kind == H_CANCEL and _cancel_code(rules) is not None:
                steps[row].follow.append(_cancel_code(rules))
    return [steps[k] for k in range(n_rows) if steps[k].follow or steps[k].error]


# ---------------------------------------------------------------------------
# Running the estimator


class _Runner:
    """Jitted single-human updates of hrcsim's estimator, one params set per empty_lead."""

    def __init__(self, rules: ReplayRules):
        import jax

        from hrcsim.model import estimator as est

        self.est = est
        self.rules = rules
        self._params: dict[float, object] = {}
        self.follow = jax.jit(est.update_follow)
        self.error = jax.jit(est.update_error)
        self.means = jax.jit(est.means)

    def params(self, empty_lead: float):
        if empty_lead not in self._params:
            self._params[empty_lead] = study_params(empty_lead, self.rules)
        return self._params[empty_lead]

    def run(self, s: Session, steps: list[Step]) -> dict:
        """Replayed p_f, p_e and b_f at every estimate row of the session."""
        params = self.params(session_empty_lead(s.first_commit_date, self.rules))
        belief = self.est.init_belief(params, STUDY_WINDOW)
        n = len(s.est_t)
        p_f = np.empty(n)
        p_e = np.empty(n)
        b_f = np.empty((n, STUDY_GRID_F))
        at = {st.row: st for st in steps}
        cur = (*(float(x) for x in self.means(params, belief)), np.asarray(belief.b_f, dtype=float))
        for k in range(n):
            st = at.get(k)
            if st is not None:
                for wrong in st.error:
                    belief = self.error(params, belief, wrong, True)
                for code in st.follow:
                    belief = self.follow(params, belief, code, True)
                cur = (*(float(x) for x in self.means(params, belief)), np.asarray(belief.b_f, dtype=float))
            p_f[k], p_e[k], b_f[k] = cur
        return {"p_f": p_f, "p_e": p_e, "b_f": b_f}


def replay_session(s: Session, rules: ReplayRules = DEFAULT_RULES) -> dict:
    """Replay one session: p_f, p_e (n_rows,) and b_f (n_rows, Gf) at its estimate rows."""
    return _Runner(rules).run(s, build_steps(s, rules))


# ---------------------------------------------------------------------------
# Comparison with the logs


def _belief_error(s: Session, b_f: np.ndarray) -> float:
    """Largest |logged - replayed| alpha_f probability over the logged distributions."""
    if not len(s.belief_t):
        return float("nan")
    rows = np.searchsorted(s.est_t, s.belief_t - TIME_MATCH_TOL)
    rows = np.clip(rows, 0, len(s.est_t) - 1)
    return float(np.max(np.abs(b_f[rows] - s.belief_prob)))


def compare_session(s: Session, rep: dict, steps: list[Step]) -> dict:
    """Per-session error measures of a replay against the logged estimates."""
    change = s.est_repeat == 0
    df = np.abs(rep["p_f"] - s.est_p_f)
    de = np.abs(rep["p_e"] - s.est_p_e)
    return {
        "id": s.id,
        "task": s.task,
        "pattern": s.pattern,
        "interview_code": s.interview_code,
        "first_commit_date": s.first_commit_date,
        "n_rows": len(s.est_t),
        "n_change_rows": int(change.sum()),
        "n_follow_obs": sum(len(st.follow) for st in steps),
        "n_error_obs": sum(len(st.error) for st in steps),
        "mae_p_f": float(df[change].mean()),
        "max_p_f": float(df[change].max()),
        "mae_p_e": float(de[change].mean()),
        "max_p_e": float(de[change].max()),
        "mae_p_f_all": float(df.mean()),
        "max_p_f_all": float(df.max()),
        "mae_p_e_all": float(de.mean()),
        "max_p_e_all": float(de.max()),
        "max_belief_f": _belief_error(s, rep["b_f"]),
        "oep_logged": oep(s.est_t_norm, s.est_p_f),
        "oep_replayed": oep(s.est_t_norm, rep["p_f"]),
    }


def replay_study(frames: StudyFrames, rules: ReplayRules = DEFAULT_RULES, progress=None) -> tuple[pd.DataFrame, dict]:
    """Replay every complete session: (one row per session, {(id, task): trajectory dict}).

    ``progress``: None, or a callable called with no argument after each session. A session whose logs do not reach the end of the task (``data.incomplete_sessions``) is not
    replayed: ``df.attrs["left_out"]`` = {"id/task": why}. Raises ``StudyDataError`` when none is left."""
    _check_rules(rules)
    runner = _Runner(rules)
    rows, trajectories = [], {}
    incomplete = incomplete_sessions(frames)
    left_out = {f"{i}/{t}": why for (i, t), why in sorted(incomplete.items())}  # str keys: attrs go into Parquet
    sessions = [s for s in sessions_of(frames) if (s.id, s.task) not in incomplete]
    if not sessions:
        raise StudyDataError(f"{frames.path}: no session reaches the end of the task, nothing to replay ("
                             + _left_out_text(left_out) + ")")
    for s in sessions:
        steps = build_steps(s, rules)
        rep = runner.run(s, steps)
        rows.append(compare_session(s, rep, steps))
        if progress is not None:
            progress()
        trajectories[(s.id, s.task)] = {
            "t_norm": s.est_t_norm, "p_f_logged": s.est_p_f, "p_e_logged": s.est_p_e,
            "p_f": rep["p_f"], "p_e": rep["p_e"], "repeat_of_prev": s.est_repeat,
        }
    df = pd.DataFrame(rows)
    df.attrs["left_out"] = left_out
    return df, trajectories


def _left_out_text(left_out: dict, limit: int | None = None) -> str:
    """``id/task (why)`` of each session left out, at most ``limit`` of them."""
    items = list(left_out.items())
    text = ", ".join(f"{key} ({why})" for key, why in items[:limit])
    return text + (f", and {len(items) - limit} more" if limit is not None and len(items) > limit else "")


def replay_folder(path: str | Path, rules: ReplayRules = DEFAULT_RULES) -> pd.DataFrame:
    """Replay a study folder; one row per session (trajectories in ``df.attrs``)."""
    df, traj = replay_study(load_study(path), rules)
    df.attrs["trajectories"] = traj
    return df


# ---------------------------------------------------------------------------
# Summaries


def group_means(df: pd.DataFrame) -> pd.DataFrame:
    """Mean logged and replayed oep per interview group (sessions weighted equally)."""
    g = df.groupby("interview_code")[["oep_logged", "oep_replayed"]].agg(["mean", "count"])
    g.columns = ["oep_logged", "n", "oep_replayed", "_n"]
    order = [c for c in INTERVIEW_GROUPS if c in g.index]
    return g.loc[order, ["n", "oep_logged", "oep_replayed"]]


def ordering_holds(means: pd.Series, order: Iterable[str] = INTERVIEW_ORDER) -> bool | None:
    """Whether the group means increase along ``order``; None if a group is missing."""
    vals = [means.get(c, np.nan) for c in order]
    if any(not np.isfinite(v) for v in vals):
        return None
    return bool(all(a < b for a, b in zip(vals, vals[1:])))


def _verdict(holds: bool | None) -> str:
    return {True: "holds", False: "does not hold", None: "not testable (a group is missing)"}[holds]


def summarise(df: pd.DataFrame) -> dict:
    """Headline numbers of one replay."""
    gm = group_means(df)
    left_out = df.attrs.get("left_out") or {}
    return {
        "n_sessions": int(len(df)),
        "n_left_out": len(left_out),
        "left_out": list(left_out),
        "median_mae_p_f": float(df["mae_p_f"].median()),
        "p90_mae_p_f": float(df["mae_p_f"].quantile(0.9)),
        "median_mae_p_e": float(df["mae_p_e"].median()),
        "p90_mae_p_e": float(df["mae_p_e"].quantile(0.9)),
        "median_mae_p_f_all": float(df["mae_p_f_all"].median()),
        "median_mae_p_e_all": float(df["mae_p_e_all"].median()),
        "max_p_f": float(df["max_p_f"].max()),
        "max_p_e": float(df["max_p_e"].max()),
        "sessions_exact_p_f": int((df["max_p_f_all"] < EXACT_TOL).sum()),
        "sessions_exact_p_e": int((df["max_p_e_all"] < EXACT_TOL).sum()),
        "oep_corr": float(np.corrcoef(df["oep_logged"], df["oep_replayed"])[0, 1]),
        "oep_mae": float((df["oep_logged"] - df["oep_replayed"]).abs().mean()),
        "group_oep_logged": gm["oep_logged"].to_dict(),
        "group_oep_replayed": gm["oep_replayed"].to_dict(),
        "ordering_logged": ordering_holds(gm["oep_logged"]),
        "ordering_replayed": ordering_holds(gm["oep_replayed"]),
    }


def rule_effects(frames: StudyFrames, variants: dict[str, ReplayRules] | None = None, progress=None) -> pd.DataFrame:
    """Headline numbers of the replay under each rule variant (one row per variant)."""
    rows = []
    for name, rules in (variants or RULE_VARIANTS).items():
        df, _ = replay_study(frames, rules, progress)
        s = summarise(df)
        rows.append({
            "rules": name,
            "median_mae_p_f": s["median_mae_p_f"],
            "p90_mae_p_f": s["p90_mae_p_f"],
            "mean_mae_p_f": float(df["mae_p_f"].mean()),
            "median_mae_p_e": s["median_mae_p_e"],
            "p90_mae_p_e": s["p90_mae_p_e"],
            "mean_mae_p_e": float(df["mae_p_e"].mean()),
            "sessions_exact_p_f": s["sessions_exact_p_f"],
            "sessions_exact_p_e": s["sessions_exact_p_e"],
            "max_belief_f": float(df["max_belief_f"].max()),
            "oep_corr": s["oep_corr"],
            "oep_mae": s["oep_mae"],
            "ordering_replayed": s["ordering_replayed"],
        })
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------
# Report

N_FIGURE_SESSIONS = 6
FIGURE_ALTERNATIVE = "apply_at=event_time"  # the rule variant drawn beside the default in the figure


def _figure_sessions(df: pd.DataFrame) -> list[tuple[int, int]]:
    """The worst sessions by MAE(p_f) and p_e, then one per interview group."""
    picks: list[tuple[int, int]] = []
    for col in ("max_p_f_all", "max_p_e_all"):
        row = df.loc[df[col].idxmax()]
        picks.append((int(row["id"]), int(row["task"])))
    for code in INTERVIEW_GROUPS:
        sub = df[df["interview_code"] == code]
        if len(sub):
            row = sub.iloc[len(sub) // 2]
            picks.append((int(row["id"]), int(row["task"])))
    seen, out = set(), []
    for key in picks:
        if key not in seen:
            seen.add(key)
            out.append(key)
    return out[:N_FIGURE_SESSIONS]


def plot_trajectories(df: pd.DataFrame, trajectories: dict, path: Path,
                      alternative: tuple[str, dict] | None = None) -> None:
    """Logged (solid) and replayed (dashed) p_f over normalised time, a few sessions.

    ``alternative`` = (label, trajectories) adds the replay under other rules (dotted).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = _figure_sessions(df)
    codes = dict(zip(zip(df["id"], df["task"]), df["interview_code"]))
    ncol = 3
    nrow = -(-len(keys) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4 * ncol, 3 * nrow), sharex=True, sharey=True, squeeze=False)
    for ax, key in zip(axes.flat, keys):
        tr = trajectories[key]
        ax.step(tr["t_norm"], tr["p_f_logged"], where="post", lw=2.5, alpha=0.5, label="logged")
        if alternative is not None and key in alternative[1]:
            alt = alternative[1][key]
            ax.step(alt["t_norm"], alt["p_f"], where="post", ls=":", color="tab:red", lw=1.2,
                    label=f"replayed, {alternative[0]}")
        ax.step(tr["t_norm"], tr["p_f"], where="post", ls="--", color="k", lw=1, label="replayed")
        ax.set_title(f"{key[0]} task {key[1]} ({codes.get(key, '')})", fontsize=9)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(keys):]:
        ax.set_visible(False)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("normalised time")
    for ax in axes[:, 0]:
        ax.set_ylabel("p_f")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _trajectory_frame(trajectories: dict) -> pd.DataFrame:
    parts = []
    for (pid, task), tr in trajectories.items():
        part = pd.DataFrame({k: np.asarray(v) for k, v in tr.items()})
        part.insert(0, "task", task)
        part.insert(0, "id", pid)
        parts.append(part)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def _fmt(x: float) -> str:
    return f"{x:.3g}" if isinstance(x, float) else str(x)


def _md_table(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_fmt(v) for v in row) + " |")
    return "\n".join(lines)


def write_report(df: pd.DataFrame, trajectories: dict, out_dir: str | Path,
                 effects: pd.DataFrame | None = None, source: str = "",
                 alternative: tuple[str, dict] | None = None, integrity: str = "") -> dict:
    """Write replay.parquet, replay_trajectories.parquet, replay.md and figures/replay_p_f.png.

    ``effects`` (from ``rule_effects``) adds the rule table; ``alternative``
    (label, trajectories) adds another rule set's replay to the figure.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    df.to_parquet(out / "replay.parquet", index=False)
    _trajectory_frame(trajectories).to_parquet(out / "replay_trajectories.parquet", index=False)
    plot_trajectories(df, trajectories, out / "figures" / "replay_p_f.png", alternative)
    s = summarise(df)
    gm = group_means(df).reset_index()
    worst = df.sort_values("max_p_f_all", ascending=False).head(5)[
        ["id", "task", "mae_p_f", "max_p_f_all", "mae_p_e", "max_p_e_all", "oep_logged", "oep_replayed"]
    ]
    order = " < ".join(INTERVIEW_ORDER)
    lines = [
        "# Replay of the study sessions through hrcsim's estimator",
        "",
        f"Source: `{source}`; {s['n_sessions']} sessions. Errors are |replayed - logged| at the logged "
        "change points (rows with repeat_of_prev == 0); `*_all` columns use every row. "
        "Rules: see docs/replay.md.",
        "",
        f"Integrity of the files: {integrity or 'not recorded'}.",
        "",
    ]
    left_out = df.attrs.get("left_out") or {}
    if left_out:
        lines += [
            f"**{len(left_out)} session(s) left out**: their logs do not reach the end of the task, so they "
            "are not replayed: " + _left_out_text(left_out) + ".",
            "",
        ]
    lines += [
        "## Headline",
        "",
        "| measure | p_f | p_e |",
        "|---|---|---|",
        f"| median per-session MAE | {s['median_mae_p_f']:.3g} | {s['median_mae_p_e']:.3g} |",
        f"| 90th percentile per-session MAE | {s['p90_mae_p_f']:.3g} | {s['p90_mae_p_e']:.3g} |",
        f"| median per-session MAE, all rows | {s['median_mae_p_f_all']:.3g} | {s['median_mae_p_e_all']:.3g} |",
        f"| largest error at a change point | {s['max_p_f']:.3g} | {s['max_p_e']:.3g} |",
        f"| sessions reproduced at every row (< {EXACT_TOL:g}) | {s['sessions_exact_p_f']} | "
        f"{s['sessions_exact_p_e']} |",
        "",
        f"Largest |logged - replayed| alpha_f probability over all logged distributions: "
        f"{df['max_belief_f'].max():.3g}.",
        "",
        f"oep (cubic fit of p_f over normalised time, integrated over [0.2, 1]): correlation of replayed "
        f"with logged {s['oep_corr']:.6f}, mean |difference| {s['oep_mae']:.3g}.",
        "",
        "## oep per interview group",
        "",
        _md_table(gm),
        "",
        f"Ordering {order}: logged {_verdict(s['ordering_logged'])}, "
        f"replayed {_verdict(s['ordering_replayed'])}.",
        "",
        "## Sessions with the largest p_f error",
        "",
        _md_table(worst),
        "",
    ]
    if effects is not None:
        lines += [
            "## Effect of each reconstruction rule",
            "",
            "Each row changes one rule from the default (first row).",
            "",
            _md_table(effects),
            "",
        ]
    lines += ["![logged vs replayed p_f](figures/replay_p_f.png)", ""]
    (out / "replay.md").write_text("\n".join(lines), encoding="utf-8")
    return s


# ---------------------------------------------------------------------------
# Command-line hook


def replay_passes(effects: bool = True) -> int:
    """How many times ``run_replay`` replays every session: once, and with ``effects`` once per
    rule variant and once for the figure's alternative."""
    return 1 + (len(RULE_VARIANTS) + 1 if effects else 0)


def run_replay(data: str, out: str, rules: ReplayRules = DEFAULT_RULES, effects: bool = True,
               quiet: bool = False, progress=None) -> dict:
    """Replay a study folder, write the report into ``out`` and return its summary.

    ``progress``: None, or a callable ``progress(n_sessions, passes)`` called once the sessions
    are known, then with no argument after each session replayed (``replay_passes`` passes)."""
    frames = load_study(data)
    tick = None
    if progress is not None:
        incomplete = incomplete_sessions(frames)
        progress(sum(k not in incomplete for k in frames.session_keys()), replay_passes(effects))
        tick = progress
    df, traj = replay_study(frames, rules, tick)
    table = rule_effects(frames, progress=tick) if effects else None
    alt = None
    if effects:
        _, alt_traj = replay_study(frames, RULE_VARIANTS[FIGURE_ALTERNATIVE], tick)
        alt = (FIGURE_ALTERNATIVE, alt_traj)
    summary = write_report(df, traj, out, effects=table, source=str(data), alternative=alt,
                           integrity=frames.integrity.text())
    summary["integrity"] = frames.integrity.text()
    if not quiet:
        left_out = df.attrs.get("left_out") or {}
        if left_out:
            print(f"WARNING: {len(left_out)} session(s) left out, their logs do not reach the end of the task: "
                  + _left_out_text(left_out, 5))
        if not frames.integrity.verified:
            print(f"WARNING: integrity of {data} {frames.integrity.text()}")
        print(
            f"replayed {summary['n_sessions']} sessions from {data}"
            + (f" ({summary['n_left_out']} left out: {', '.join(summary['left_out'])})" if left_out else "")
            + ": "
            f"MAE p_f median {summary['median_mae_p_f']:.2g} (p90 {summary['p90_mae_p_f']:.2g}), "
            f"p_e median {summary['median_mae_p_e']:.2g} (p90 {summary['p90_mae_p_e']:.2g}); "
            f"oep corr {summary['oep_corr']:.4f}; "
            f"{' < '.join(INTERVIEW_ORDER)} {_verdict(summary['ordering_replayed'])}; "
            f"report in {out}"
        )
        print(f"  integrity: {frames.integrity.text()}")
    return summary


def _args_dict(cfg_or_args) -> dict:
    if isinstance(cfg_or_args, (list, tuple)):
        out = {}
        for item in cfg_or_args:
            key, sep, value = str(item).partition("=")
            if not sep:
                raise ValueError(f"expected key=value, got {item!r}")
            out[key.strip()] = value.strip()
        return out
    if isinstance(cfg_or_args, dict):
        return dict(cfg_or_args)
    try:  # an OmegaConf DictConfig
        from omegaconf import OmegaConf

        if OmegaConf.is_config(cfg_or_args):
            return OmegaConf.to_container(cfg_or_args, resolve=True)
    except ImportError:
        pass
    return dict(vars(cfg_or_args))


def main_replay(cfg_or_args, progress=None) -> dict:
    """Entry of ``hrcsim replay data=PATH out=PATH [effects=false]``.

    Accepts a mapping, a config object or a list of ``key=value`` strings.
    Rule overrides are passed as ``rules.NAME=VALUE``.
    """
    args = _args_dict(cfg_or_args)
    if "data" not in args or "out" not in args:
        raise ValueError("hrcsim replay needs data=PATH and out=PATH")
    overrides = {}
    fields = {f.name: f for f in dataclasses.fields(ReplayRules)}
    for key, value in args.items():
        if key.startswith("rules."):
            name = key[len("rules."):]
            if name not in fields:
                raise ValueError(f"unknown replay rule {name!r}; known: {sorted(fields)}")
            default = getattr(DEFAULT_RULES, name)
            if isinstance(default, bool):
                value = str(value).lower() in ("1", "true", "yes")
            elif isinstance(default, float):
                value = float(value)
            elif name == "empty_lead" and value != "date":
                value = float(value)
            overrides[name] = value
    rules = dataclasses.replace(DEFAULT_RULES, **overrides)
    effects = str(args.get("effects", "true")).lower() in ("1", "true", "yes")
    return run_replay(str(args["data"]), str(args["out"]), rules, effects=effects, progress=progress)
