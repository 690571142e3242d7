"""The Hydra config of every command: where it lives, composing it, checking it, explaining it.

``precheck`` is what the CLI runs before it starts a Hydra app: it composes and checks the
config of the run (of every cell of a multirun, as ``hrcsim sweep`` does), so that a mistake
exits 2 with one message before anything is imported, started or written. Nothing here
imports JAX.
"""

from __future__ import annotations

import typing
from dataclasses import MISSING as NO_DEFAULT
from pathlib import Path

from hrcsim import config, validate
from hrcsim.config import conf_dir


def compose(overrides: list[str]):
    """The composed config for these overrides, outside any Hydra app (no run folder)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    config.register()
    try:
        with initialize_config_dir(config_dir=conf_dir(), version_base="1.3"):
            return hydra_compose(config_name="config", overrides=overrides)
    except (HydraException, OmegaConfBaseException) as exc:
        raise validate.from_hydra(exc, overrides) from None


def prepare(cfg, overrides=()):
    """The typed config objects of ``cfg``, checked; a ``ConfigError`` names what is wrong."""
    return validate.typed(cfg, overrides)


def precheck(overrides: list[str], multirun: bool = False) -> int:
    """Compose and check the config of a run, or of every cell of a multirun; the number of cells.

    Raises a ``UserError`` (exit 2) naming the key, the value, what is allowed and, in a
    multirun, the cells that have it, before any cell runs.
    """
    from hrcsim.paper import sweep

    if not multirun:
        swept = [o for o in overrides if len(sweep.expand_checked([o])) > 1]
        if swept:
            raise validate.ConfigError(f"{' '.join(swept)}: a list of values runs one cell per value; "
                                       "add -m (--multirun) for that, or give one value")
    jobs = sweep.expand_checked(overrides) if multirun else [list(overrides)]
    return len(sweep.check_jobs(jobs, None if multirun else []))


def compose_planner(name: str):
    """A planner variant's config, composed inside the running Hydra app."""
    from hydra import compose as hydra_compose
    from omegaconf import OmegaConf

    return OmegaConf.to_object(hydra_compose(config_name="config", overrides=[f"planner={name}"])).planner


def hydra_app(fn):
    """``fn`` as a Hydra application over the package's configs."""
    import hydra

    return hydra.main(config_path=conf_dir(), config_name="config", version_base="1.3")(fn)


# --- what every key means: ``hrcsim run --help`` and the key table of docs/model.md ----------------


def group_options() -> dict[str, list[str]]:
    """Config group -> its options in the config folder (the ``*_schema`` entries are not options)."""
    root = Path(conf_dir())
    return {d.name: sorted(p.stem for p in d.glob("*.yaml"))
            for d in sorted(root.iterdir()) if d.is_dir() and d.name != "hydra"}


def _type_name(t) -> str:
    if typing.get_origin(t) is typing.Union:
        return " | ".join("null" if a is type(None) else a.__name__ for a in typing.get_args(t))
    return getattr(t, "__name__", str(t))


def key_rows() -> list[tuple[str, str, str, str, str]]:
    """(key, type, default, allowed, meaning) of every declared key, in schema order."""
    rows = []
    for key, f in validate.declared().items():
        owner = config.RunConfig
        *heads, _ = key.split(".")
        for h in heads:
            owner = typing.get_type_hints(owner)[h]
        t = typing.get_type_hints(owner)[f.name]
        default = f.default_factory() if f.default_factory is not NO_DEFAULT else f.default
        chk = f.metadata.get("check")
        rows.append((key, _type_name(t), _show(default), chk.describe() if chk else "?", f.metadata.get("help", "")))
    return rows


def _show(v) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, str):
        return v if v else "''"
    return str(v).replace("'", "")


HELP_HEAD = """usage: hrcsim {command} [-m] [key=value ...] [group=option ...]

  -m, --multirun   one run per combination of comma-separated values (key=a,b); every
                   cell is composed and checked before the first runs
  --cfg job        print the composed config and exit; --hydra-help: Hydra's own options

A mistake (an unknown key, a value out of its range) exits 2 with one message, before
anything runs. Defaults below are the schema's: a group option (scenario=sim2022,
population=study, dynamics=mjx) sets some keys otherwise; `--cfg job` shows the result.
"""


def help_text(command: str = "run") -> str:
    """``hrcsim run --help``: the config groups and every key with its type, default, range and meaning."""
    import textwrap

    lines = [HELP_HEAD.format(command=command), "Config groups (group=option):"]
    for g, opts in group_options().items():
        lines.append(f"  {g}: {', '.join(opts)}")
    lines += ["", "Keys (key=value): type, default; what is allowed; what it means"]
    entries = _mapping_defaults()
    section = None
    for key, t, default, allowed, meaning in key_rows():
        head = key.rsplit(".", 1)[0] if "." in key else ""
        if head != section:
            section = head
            lines.append(f"\n  [{head or 'top level'}]")
        lines.append(f"  {key}: {t} = {default}")
        for text in (f"allowed: {allowed}", meaning):
            lines += textwrap.wrap(text, width=96, initial_indent="      ", subsequent_indent="        ")
        for entry, value in entries.get(key, {}).items():  # a mapping's entries are keys too
            lines.append(f"    {key}.{entry}: {_type_name(type(value))} = {_show(value)}")
    lines += ["", EXIT_CODES]
    return "\n".join(lines) + "\n"


EXIT_CODES = """Exit codes: 0 done; 2 a user error (a bad key, value, override or path; a run whose
health check failed); 1 an internal error (a bug: please report it with the traceback)."""


def _mapping_defaults() -> dict[str, dict]:
    """key -> its default entries, for the keys whose value is a mapping (their entries are keys too)."""
    out = {}
    for key, f in validate.declared().items():
        default = f.default_factory() if f.default_factory is not NO_DEFAULT else f.default
        if isinstance(default, dict):
            out[key] = default
    return out


def markdown_table() -> str:
    """The key table of docs/model.md, generated from the schema (tests/test_config.py keeps it current)."""
    out = ["| key | type | default | allowed | meaning |", "|---|---|---|---|---|"]
    for row in key_rows():
        cells = [c.replace("|", "\\|").replace("\n", " ") for c in row]
        out.append(f"| `{cells[0]}` | {cells[1]} | `{cells[2]}` | {cells[3]} | {cells[4]} |")
    return "\n".join(out) + "\n"


KEY_TABLE_START = "<!-- key table: generated by `python -m hrcsim.app.configs` from hrcsim/config.py -->"
KEY_TABLE_END = "<!-- end of key table -->"


def write_key_table(doc: Path) -> None:
    """Put the generated key table into ``doc`` between its markers (appended with a heading if absent)."""
    text = doc.read_text()
    block = f"{KEY_TABLE_START}\n{markdown_table()}{KEY_TABLE_END}"
    if KEY_TABLE_START in text:
        head, rest = text.split(KEY_TABLE_START, 1)
        text = head + block + rest.split(KEY_TABLE_END, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n## Every key: type, default, allowed values, meaning\n\n" + block + "\n"
    doc.write_text(text)


# --- docs/inputs.md: what is refused, what degrades a run, what is accepted ---------------------------------

INPUTS_HEAD = """# Inputs: what is refused, what degrades a run, what is accepted

Generated by `python -m hrcsim.app.configs` from the schema (`hrcsim/config.py`), the rules across keys
(`hrcsim/validate.py`), the trust rules (`hrcsim/trust.py`) and the health checks (`hrcsim/run/health.py`);
`tests/test_config.py` keeps this page current and refuses every value listed as refused below through
the same checks. Every refusal happens before anything runs or is written: one message naming the key,
the value and what is allowed, exit code 2.
"""


def _cell(v) -> str:
    return str(v).replace("|", "\\|").replace("\n", " ")


def inputs_markdown() -> str:
    """The reference page of every input's fate: per key, across keys, overrides needing --trust, degradation."""
    from hrcsim import trust
    from hrcsim.run import health

    out = [INPUTS_HEAD, "## Each key", "",
           "Accepted: any value its check allows; refused: every other (the examples are generated from the check "
           "and refused in `tests/test_config.py`).", "",
           "| key | accepted | refused, e.g. |", "|---|---|---|"]
    for key, f in validate.declared().items():
        chk = f.metadata.get("check")
        bad = ", ".join(f"`{_show(v)}`" for v in chk.bad()[:3]) if chk else ""
        out.append(f"| `{key}` | {_cell(chk.describe() if chk else '?')} | {_cell(bad)} |")
    out += ["", "## Across keys", "", "Refused when the keys together break the rule (each rule runs once its keys "
            "pass on their own).", "", "| rule | keys |", "|---|---|"]
    for keys, fn in validate.RULES:
        doc = (fn.__doc__ or fn.__name__).strip().splitlines()[0]
        out.append(f"| {_cell(doc)} | {', '.join(f'`{k}`' for k in keys)} |")
    out += ["", "## Overrides that need `--trust`", "",
            "From the command line and from a sweep file's `overrides`, `params` and `grids` alike; `out` and "
            "`overwrite` are refused in a sweep file even with `--trust`, and so is a key given both in `params` "
            "and a grid. `--config-dir`, `--config-path`, `--config-name` and `--experimental-rerun` are always "
            "refused.", "", "| override | why it is refused |", "|---|---|"]
    out += [f"| `{_cell(o)}` | {_cell(trust.why_refused(o))} |" for o in trust.EXAMPLES]
    out += ["", "Accepted without it, e.g.: " + ", ".join(f"`{o}`" for o in trust.ALLOWED_EXAMPLES) + ".", "",
            "## What degrades a run", "",
            "A degraded run writes its results, marks its manifest `hrcsim-cell/1+degraded` (a sweep recomputes it, "
            "`hrcsim report` leaves it out, naming why) and exits 2. Below its limit, each is a warning.", "",
            "| condition | limit |", "|---|---|"]
    out += [f"| {_cell(what)} | `{key}` |" if key != "-" else f"| {_cell(what)} | none |"
            for what, key in health.CONDITIONS]
    return "\n".join(out) + "\n"


def write_docs(root: Path) -> None:
    """docs/model.md's key table and docs/inputs.md, from the code."""
    write_key_table(root / "model.md")
    (root / "inputs.md").write_text(inputs_markdown())


if __name__ == "__main__":
    import sys

    write_docs(Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).resolve().parents[2] / "docs"))
