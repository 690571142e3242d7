"""Checks of a composed config before any work starts.

Per key: the constraint that each field of ``hrcsim.config`` declares beside its type and
default (``param(default, check, help)``) is applied to that key's value. Across keys: the few
rules below (``@rule``), each naming the keys it reads, run only once those keys passed their own
checks. Each failure names the key, the value and what is allowed; all failures are reported
together. Hydra's and OmegaConf's composition errors (a misspelt key, an unknown config group
option, a value of the wrong type) are said the same way (``from_hydra``). The CLI turns a
``ConfigError`` into one message and exit code 2, without a traceback.

Imports nothing heavy (no JAX, no solver), so that the CLI can check a config before it starts one.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import re
import typing
from pathlib import Path

from hrcsim import config
from hrcsim.errors import UserError
from hrcsim.model import scenario as scenario_mod
from hrcsim.model import task


class ConfigError(UserError):
    """A config value outside what the model allows, or a key the schema does not have."""


# --- the declared keys ---------------------------------------------------------------------------


@functools.cache
def declared() -> dict[str, dataclasses.Field]:
    """Every leaf key of the schema (``scenario.sim2022.step_s``) -> its dataclass field, in schema order."""
    out: dict[str, dataclasses.Field] = {}

    def walk(cls, prefix: str) -> None:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if dataclasses.is_dataclass(hints[f.name]):
                walk(hints[f.name], f"{prefix}{f.name}.")
            else:
                out[prefix + f.name] = f

    walk(config.RunConfig, "")
    return out


def sections() -> list[str]:
    """The dotted names of the schema's sections (``scenario``, ``scenario.sim2022``, ...)."""
    return sorted({".".join(k.split(".")[:i]) for k in declared() for i in range(1, k.count(".") + 1)})


def check_of(key: str):
    """The constraint that applies to a key: its field's, or for a mapping's entry
    (``scenario.human_table.green``) the mapping's value check; a list item (``study.p_follow[0]``)
    gets its list's. None for an undeclared key."""
    key = re.sub(r"\[\d+\]", "", key)
    fields = declared()
    if key in fields:
        return fields[key].metadata.get("check")
    head, _, _ = key.rpartition(".")
    parent = check_of(head) if head else None
    if isinstance(parent, config.MapOf):
        return parent.values
    return None


def choices(key: str) -> tuple:
    """The names a ``OneOf`` key allows."""
    return check_of(key).choices


# Names other modules use (human.policy is checked again where the engine is built).
PLANNERS = config.PLANNERS
HUMAN_POLICIES = choices("human.policy")
DYNAMICS = choices("dynamics.name")


def _get(obj, dotted: str):
    for k in dotted.split("."):
        obj = obj[k] if isinstance(obj, dict) else getattr(obj, k)
    return obj


# --- rules across keys ---------------------------------------------------------------------------

RULES: list[tuple[tuple[str, ...], typing.Callable]] = []


def rule(*keys: str):
    """Register a rule across ``keys``: ``fn(cfg)`` yields messages; it runs when those keys passed."""

    def register(fn):
        RULES.append((keys, fn))
        return fn

    return register


@functools.cache
def _patterns(path: str) -> dict:
    return scenario_mod.load_patterns(path)


def _load_patterns(path: str) -> dict | str:
    """The patterns of a patterns file, or the message that says why they cannot be read."""
    try:
        return _patterns(path)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return f"scenario.patterns_file={path!r}: cannot be read as a patterns file ({exc})"


@rule("scenario.name", "scenario.pattern", "scenario.patterns_file")
def _pattern_known(c):
    """The pattern is one of the patterns file's (sim2022 has its own fixed pattern)."""
    s = c.scenario
    patterns = _load_patterns(s.patterns_file)
    if isinstance(patterns, str):
        yield patterns
    elif s.name == "sim2022" and s.pattern != "sim2022":
        yield (f"scenario.pattern={s.pattern!r}: the sim2022 world has its own fixed pattern "
               "(scenario.sim2022.colors); allowed: ['sim2022']")
    elif s.name != "sim2022" and s.pattern not in patterns:
        yield f"scenario.pattern={s.pattern!r}: unknown pattern; allowed: {sorted(patterns)}"


@rule("scenario.name", "scenario.pattern", "scenario.patterns_file", "scenario.human_stock",
      "scenario.robot_stock", "scenario.shared_stock", "scenario.sim2022.colors")
def _stocks_cover_pattern(c):
    """The stocks hold enough blocks of every colour for the pattern."""
    s = c.scenario
    if s.name == "sim2022":
        cols = [col for ws in s.sim2022.colors for col in ws]
        have = s.human_stock + (0 if s.shared_stock else s.robot_stock)
        for col in task.COLORS:
            if have < cols.count(col):
                yield f"scenario.human_stock={s.human_stock!r}: the pattern needs {cols.count(col)} {col} blocks"
        return
    patterns = _load_patterns(s.patterns_file)
    if isinstance(patterns, str) or s.pattern not in patterns:
        return  # said by _pattern_known
    for col in task.COLORS:
        k = patterns[s.pattern].count(col)
        if s.human_stock + s.robot_stock < k:
            yield (f"scenario.human_stock + scenario.robot_stock = {s.human_stock + s.robot_stock}: "
                   f"pattern {s.pattern} needs {k} {col} blocks; the task cannot be completed")


@rule("scenario.name", "scenario.robot_table", "robot.durations", "robot.measured_s")
def _measured_times_cover_tables(c):
    """robot.durations=measured has a time for every robot table."""
    if c.scenario.name != "kitting" or c.robot.durations != "measured":
        return
    missing = sorted(set(c.scenario.robot_table.values()) - set(c.robot.measured_s))
    if missing:
        yield (f"robot.measured_s={dict(c.robot.measured_s)!r}: robot.durations=measured needs a time for "
               f"every robot table of scenario.robot_table; missing {missing}")


@rule("robot.plan_time_s", "dynamics.name")
def _plan_time_event_only(c):
    """Planning time counts as simulated time under dynamics=event only."""
    if c.robot.plan_time_s and c.dynamics.name == "mjx":
        yield f"robot.plan_time_s={c.robot.plan_time_s!r}: allowed with dynamics=mjx: 0 (planning time is event-only)"


@rule("population.think_time", "dynamics.name")
def _think_time_event_only(c):
    """The human's think time exists under dynamics=event only."""
    if c.population.think_time and c.dynamics.name == "mjx":
        yield (f"population.think_time={c.population.think_time!r}: allowed with dynamics=mjx: false "
               "(the human's think time is event-only)")


@rule("population.held_out_folds", "population.kind")
def _held_out_study_only(c):
    """Held-out folds are of the real participants: population=study only."""
    if c.population.held_out_folds is not None and c.population.kind != "study":
        yield (f"population.held_out_folds={c.population.held_out_folds!r}: allowed with population.kind="
               f"{c.population.kind!r}: null (held-out folds are of the real study's participants; population=study)")


@rule("solver.allocation", "planner.startable_ties")
def _classes_need_a_tie_rule(c):
    """solver.allocation=classes needs an explicit planner.startable_ties."""
    if c.solver.allocation == "classes" and c.planner.startable_ties == "solver":
        yield ("solver.allocation='classes': allowed with planner.startable_ties='solver': no; set "
               "planner.startable_ties to robot or human (the class model has no search order among tied "
               "spots to leave the choice to, and its own choice moves the tables: docs/model.md, "
               "\"Interchangeable subtasks\")")


@rule("dynamics.kinematics", "dynamics.name")
def _mjx_room_only(c):
    """dynamics=mjx steps the room: dynamics.kinematics=room."""
    kin = c.dynamics.kinematics
    if kin != "room" and c.dynamics.name == "mjx":
        yield f"dynamics.kinematics={kin!r}: allowed with dynamics=mjx: ['room'] (the MJX room steps its agents)"


BELIEF_KEYS = ("adaptive", "fixed_p_f", "fixed_p_e", "oracle")


@functools.cache
def planner_beliefs(name: str) -> dict:
    """The beliefs ``conf/planner/<name>.yaml`` gives its planner (schema defaults where it is silent)."""
    import yaml

    given = yaml.safe_load((Path(config.conf_dir()) / "planner" / f"{name}.yaml").read_text()) or {}
    defaults = config.PlannerConfig()
    return {k: given.get(k, getattr(defaults, k)) for k in BELIEF_KEYS}


@rule("planner.name", *(f"planner.{k}" for k in BELIEF_KEYS))
def _planner_is_what_its_name_says(c):
    """The planner's name labels every result: its beliefs must be that planner's."""
    p = c.planner
    try:
        want = planner_beliefs(p.name)
    except OSError:
        return  # a conf folder without this planner's file: nothing to compare with
    others = [n for n in config.PLANNERS if n != p.name]
    # An adaptive planner never reads the fixed beliefs: only its adaptive and oracle flags can contradict its name.
    for k in ("adaptive", "oracle") if want["adaptive"] else BELIEF_KEYS:
        if getattr(p, k) != want[k]:
            yield (f"planner.{k}={getattr(p, k)!r}: planner {p.name!r} plans with {k}={want[k]!r} "
                   f"(conf/planner/{p.name}.yaml), and its name labels the results; choose the planner by "
                   f"name instead: planner={' or planner='.join(others)}")


@rule("human.drift.at_fraction", "human.drift.p_follow", "human.drift.p_error")
def _drift_needs_a_time(c):
    """A drift target needs a drift time (human.drift.at_fraction)."""
    d = c.human.drift
    if d.at_fraction is None:
        for k in ("p_follow", "p_error"):
            if getattr(d, k) is not None:
                yield (f"human.drift.{k}={getattr(d, k)!r}: has no effect without human.drift.at_fraction "
                       "(when the change happens)")


@rule("human.drift.at_fraction", "human.drift.to_fraction")
def _gradual_drift_ends_after_it_starts(c):
    """A gradual change (human.drift.to_fraction) needs a start (at_fraction) before its end."""
    d = c.human.drift
    if d.to_fraction is None:
        return
    if d.at_fraction is None:
        yield (f"human.drift.to_fraction={d.to_fraction!r}: a gradual change needs its start, "
               "human.drift.at_fraction")
    elif d.to_fraction < d.at_fraction:
        yield (f"human.drift.to_fraction={d.to_fraction!r}: the change would end before it starts "
               f"(human.drift.at_fraction={d.at_fraction!r}); allowed: at_fraction to 1")


@rule("human.drift.at_fraction", "human.drift.p_follow", "human.drift.p_error")
def _drift_needs_a_target(c):
    """A drift time needs a drift target (human.drift.p_follow and/or p_error)."""
    d = c.human.drift
    if d.at_fraction is not None and d.p_follow is None and d.p_error is None:
        yield (f"human.drift.at_fraction={d.at_fraction!r}: a change with nothing to change to; give "
               "human.drift.p_follow and/or human.drift.p_error (the values after it), or leave it null")


@rule("human.speed", "episode.timeout_s", "robot", "scenario", "planner.assumed_human_speed")
def _one_action_fits_an_episode(c):
    """An action longer than the episode's cap means no episode can finish: refused, not run to zeros."""
    try:
        scen = scenario_mod.build(c.scenario, c.robot, float(c.planner.assumed_human_speed))
    except (OSError, ValueError, KeyError, TypeError):
        return  # an unreadable scenario is said by the rules above
    cap = float(c.episode.timeout_s)
    human = float(scen.human_spot_time(float(c.human.speed)).max())
    if not human <= cap:
        yield (f"human.speed={c.human.speed!r}: the human's longest subtask then takes {human:.3g} s, longer than "
               f"episode.timeout_s={cap:g}: no episode could finish (a speed in m/s, e.g. the nominal 1.2)")
    robot = float(max(scen.robot_exec_spot.max(), scen.robot_return_exec_s.max())) + float(c.robot.sa_dwell_s)
    if not robot <= cap:
        yield (f"robot.sa_dwell_s={c.robot.sa_dwell_s!r}: the robot's longest action then takes {robot:.3g} s, longer "
               f"than episode.timeout_s={cap:g}: no episode could finish")


@rule("population.kind", "population.patterns", "scenario.patterns_file")
def _study_patterns_known(c):
    """population=study simulates patterns of the patterns file."""
    if c.population.kind != "study":
        return  # kind=cell never reads population.patterns
    patterns = _load_patterns(c.scenario.patterns_file)
    if isinstance(patterns, str):
        return  # said by _pattern_known
    unknown = [x for x in c.population.patterns if x not in patterns]
    if unknown:
        yield f"population.patterns={list(c.population.patterns)!r}: unknown {unknown}; allowed: {sorted(patterns)}"


# --- checking a config ---------------------------------------------------------------------------


def problems(cfg) -> list[str]:
    """Every message of a typed run config (``OmegaConf.to_object`` of a composed one): keys, then rules."""
    msgs: list[str] = []
    refused: set[str] = set()
    for key, f in declared().items():
        chk = f.metadata.get("check")
        if chk is None:
            continue  # tests/test_config.py refuses a field without one
        for k, v, why in chk.problems(_get(cfg, key), cfg, key):
            msgs.append(f"{k}={v!r}: {why}")
            refused.add(key)
    for keys, fn in RULES:
        if not any(r == k or r.startswith(k + ".") for k in keys for r in refused):
            msgs.extend(fn(cfg))
    return msgs


def check(cfg) -> None:
    """Raise ``ConfigError`` listing every invalid value of a typed run config."""
    msgs = problems(cfg)
    if msgs:
        raise ConfigError("invalid configuration:\n  " + "\n  ".join(msgs))


def unknown_keys(container: dict, prefix: str = "") -> list[str]:
    """The dotted keys of a composed config (as plain containers) that the schema does not declare."""
    fields = declared()
    out = []
    for k, v in container.items():
        path = f"{prefix}{k}"
        if path in fields:
            continue
        if isinstance(v, dict) and any(d.startswith(path + ".") for d in fields):
            out += unknown_keys(v, path + ".")
        else:
            out.append(path)
    return out


def closest(key: str) -> list[str]:
    """The valid keys (and sections) nearest to a misspelt one."""
    words = list(declared()) + sections()
    near = difflib.get_close_matches(key, words, n=3, cutoff=0.6)
    if not near and "." in key:  # a misspelt last part: compare within its section
        head, last = key.rsplit(".", 1)
        near = [f"{head}.{m}" for m in difflib.get_close_matches(
            last, [d[len(head) + 1:] for d in words if d.startswith(head + ".")], n=3, cutoff=0.5)]
    return near


def unknown_key_message(key: str) -> str:
    near = closest(key)
    hint = f"; the closest valid keys: {', '.join(near)}" if near else "; `hrcsim run --help` lists every key"
    return f"{key}: unknown key{hint}"


def typed(cfg, overrides=()):
    """The checked typed config of a composed one: no undeclared key, every type and value allowed."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    extra = unknown_keys(OmegaConf.to_container(cfg, resolve=False))
    if extra:
        raise ConfigError("invalid configuration:\n  " + "\n  ".join(unknown_key_message(k) for k in extra))
    try:
        obj = OmegaConf.to_object(cfg)
    except OmegaConfBaseException as exc:
        raise from_hydra(exc, overrides) from None
    check(obj)
    return obj


# --- Hydra's and OmegaConf's errors, said as hrcsim says its own ----------------------------------


def _values(overrides) -> dict:
    out = {}
    for o in overrides or ():
        if "=" in str(o):
            k, v = str(o).split("=", 1)
            out[k.lstrip("+~")] = v
    return out


def from_hydra(exc, overrides=()) -> ConfigError:
    """A ``ConfigError`` that says what a Hydra/OmegaConf composition error means for the user."""
    from hydra.errors import MissingConfigException, OverrideParseException
    from omegaconf.errors import ConfigKeyError, ConfigTypeError, ValidationError

    cause = exc.__cause__ if exc.__cause__ is not None else exc
    if isinstance(exc, MissingConfigException) and exc.options is not None and exc.missing_cfg_file:
        group, _, name = str(exc.missing_cfg_file).rpartition("/")
        options = [o for o in exc.options if not o.endswith("_schema")]
        return ConfigError(f"{group}={name}: unknown {group} config; allowed: {', '.join(options)}")
    if isinstance(exc, OverrideParseException):
        why = [ln.strip() for ln in str(exc).splitlines()[1:] if ln.strip() and not ln.startswith("See http")]
        return ConfigError(f"cannot read the override {exc.override!r}: {'; '.join(why) or 'not key=value'} "
                           "(the form is key=value; quote a value with spaces or brackets)")
    key = getattr(cause, "full_key", None) or ""
    m = re.search(r"Could not override '([^']+)'", str(exc))
    if m or isinstance(cause, ConfigKeyError):  # ConfigAttributeError is a ConfigKeyError too
        return ConfigError(unknown_key_message(m.group(1) if m else key))
    if isinstance(cause, ConfigTypeError) and "deletion" in str(cause):
        return ConfigError(f"~{key}: a key of the schema cannot be deleted; set it to a value instead")
    if isinstance(cause, ValidationError) and key:
        chk = check_of(key)
        given = _values(overrides).get(key)
        m = re.search(r"Value '(.*?)'", str(cause))
        value = given if given is not None else (m.group(1) if m else "?")
        allowed = f"must be {chk.describe()}" if chk is not None else str(cause).splitlines()[0]
        return ConfigError(f"invalid configuration:\n  {key}={value}: {allowed}")
    lines = [str(exc).strip().splitlines()[0]] if str(exc).strip() else []
    if cause is not exc and str(cause).strip():
        lines.append(str(cause).strip().splitlines()[0])
    return ConfigError("invalid configuration: " + ": ".join(lines or [type(exc).__name__]))
