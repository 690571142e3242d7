"""Every key is checked where it is declared: each leaf of the composed configs has a constraint
(``hrcsim.config``), a value generated from it is refused, through the real CLI with exit 2."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from hrcsim import config, validate
from hrcsim.app import configs
from hrcsim.paper.sweep import hydra_value

REPO = Path(__file__).resolve().parents[1]
BASES = {"default": [], "sim2022": ["scenario=sim2022"], "study": ["population=study"]}


def _leaves(d, prefix=""):
    """Dotted leaf keys of a composed config as containers: lists are values, mappings are walked."""
    for k, v in d.items():
        if isinstance(v, dict) and v:
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}"


COMPOSED = {name: configs.compose(ov) for name, ov in BASES.items()}
TYPED = {name: OmegaConf.to_object(c) for name, c in COMPOSED.items()}
LEAVES = {name: list(_leaves(OmegaConf.to_container(c))) for name, c in COMPOSED.items()}
ALL_LEAVES = sorted({k for ks in LEAVES.values() for k in ks})


def _set(cfg, dotted: str, value):
    """A deep copy of a typed config with one leaf (a field or a mapping's entry) replaced."""
    cfg = copy.deepcopy(cfg)
    *heads, last = dotted.split(".")
    node = cfg
    for h in heads:
        node = node[h] if isinstance(node, dict) else getattr(node, h)
    if isinstance(node, dict):
        node[last] = value
    else:
        setattr(node, last, value)
    return cfg


def test_every_field_declares_a_check_and_a_meaning():
    for key, f in validate.declared().items():
        assert isinstance(f.metadata.get("check"), config.Check), f"{key}: no declared check (use config.param)"
        assert f.metadata.get("help"), f"{key}: no help text"


def test_the_defaults_pass_their_own_checks():
    for name, cfg in TYPED.items():
        assert validate.problems(cfg) == [], name


@pytest.mark.parametrize("key", ALL_LEAVES)
def test_each_leaf_key_has_a_constraint_that_refuses_what_it_generates(key):
    chk = validate.check_of(key)
    assert chk is not None, f"{key}: a leaf of the composed config without a declared constraint"
    bad = chk.bad()
    assert bad, f"{key}: its constraint generates no refused value"
    bases = [n for n, ks in LEAVES.items() if key in ks]
    for v in bad:
        refused = [n for n in bases if any(m.startswith(key) for m in validate.problems(_set(TYPED[n], key, v)))]
        assert refused, f"{key}={v!r} passes in {bases}"


def test_model_names_spelt_out_in_the_schema_match_the_model():
    from hrcsim.dynamics import kinematics
    from hrcsim.model import scenario, task
    from hrcsim.planning import planner

    assert config.COLORS == task.COLORS and config.WORLDS == scenario.WORLDS
    assert (config.N_WORKSPACES, config.SPOTS_PER_WORKSPACE) == (task.N_WORKSPACES, task.SPOTS_PER_WORKSPACE)
    for name in PLANNER_VOCABULARIES:  # declared once, in the schema; the planner imports them
        assert getattr(planner, name) is getattr(config, name), name
    assert config.KINEMATICS == kinematics.MODES
    assert set(config.PLANNERS) == set(configs.group_options()["planner"])


PLANNER_VOCABULARIES = ("KEEP_STARTABLE", "ROBOT_SWITCH", "ASSIGN_WHEN", "FIXED_ALLOCATION", "FIRST_ACTION",
                        "STARTABLE_TIES", "ALLOCATIONS", "BUILDS")


def test_no_module_declares_a_vocabulary_of_the_schema_again():
    """Each option's allowed values are declared once (hrcsim/config.py): no other module assigns them."""
    import ast

    pkg = REPO / "hrcsim"
    names = set(PLANNER_VOCABULARIES)
    again = []
    for f in sorted(pkg.rglob("*.py")):
        if f.name == "config.py" and f.parent == pkg:
            continue
        for node in ast.parse(f.read_text()).body:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(
                node, ast.AnnAssign) else []
            again += [f"{f.relative_to(REPO)}: {t.id}" for t in targets if isinstance(t, ast.Name) and t.id in names]
    assert again == []


def _sample() -> list[str]:
    """The first leaf of every section, and one leaf of each kind of container: a dozen or so keys."""
    keys, seen = [], set()
    for k in LEAVES["default"]:
        section = k.rsplit(".", 1)[0] if "." in k else ""
        if section not in seen:
            seen.add(section)
            keys.append(k)
    return list(dict.fromkeys(keys + ["human.assign_poly", "study.planners", "seed", "devices", "out"]))


def hrcsim(*args, cwd):
    return subprocess.run([sys.executable, "-m", "hrcsim.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


@pytest.mark.parametrize("key", _sample())
@pytest.mark.slow
def test_a_generated_bad_value_exits_2_through_the_cli_before_anything_is_written(key, tmp_path):
    value = validate.check_of(key).bad()[0]
    cwd, out = tmp_path / "cwd", tmp_path / "out"
    cwd.mkdir()
    args = ["run", f"{key}={hydra_value(value)}"] + ([] if key == "out" else [f"out={out}"])
    p = hrcsim(*args, cwd=cwd)
    assert p.returncode == 2, (args, p.stdout, p.stderr)
    assert key in p.stderr and "Traceback" not in p.stderr
    assert not out.exists() and not any(cwd.iterdir())


def test_help_lists_every_key_from_the_schema():
    text = configs.help_text("run")
    for key, t, default, allowed, meaning in configs.key_rows():
        assert f"  {key}: {t} = {default}" in text
    assert "_schema" not in text and "Powered by Hydra" not in text


def test_docs_key_table_is_generated_from_the_schema():
    """docs/model.md's key table is the schema's; regenerate it with ``python -m hrcsim.app.configs``."""
    doc = (REPO / "docs" / "model.md").read_text()
    assert configs.markdown_table() in doc


def test_errors_are_reported_together_and_rules_skip_refused_keys():
    cfg = _set(_set(TYPED["default"], "scenario.human_stock", -1), "human.p_follow", math.nan)
    msgs = validate.problems(cfg)
    assert any(m.startswith("scenario.human_stock=-1") for m in msgs)
    assert any(m.startswith("human.p_follow=nan") for m in msgs)
    assert not any("cannot be completed" in m for m in msgs)  # the stock rule did not run on a refused stock


def test_docs_inputs_page_is_generated_from_the_code():
    """docs/inputs.md (refused, degraded, accepted) is the code's; regenerate it with ``python -m hrcsim.app.configs``."""
    assert (REPO / "docs" / "inputs.md").read_text() == configs.inputs_markdown()


def test_every_rule_across_keys_says_what_it_refuses():
    for keys, fn in validate.RULES:
        assert fn.__doc__ and fn.__doc__.strip(), f"{fn.__name__}: no docstring for docs/inputs.md"
