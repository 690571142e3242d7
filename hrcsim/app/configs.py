"""The Hydra config of every command: where it lives, composing it, checking it."""

from __future__ import annotations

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
        raise validate.ConfigError(str(exc)) from None


def prepare(cfg):
    """The typed config objects of ``cfg``, checked; a ``ConfigError`` names what is wrong."""
    from omegaconf import OmegaConf

    try:
        obj = OmegaConf.to_object(cfg)
    except Exception as exc:  # omegaconf's validation errors name the key and the value
        if type(exc).__module__.startswith("omegaconf"):
            raise validate.ConfigError(f"invalid configuration: {exc}") from None
        raise
    validate.check(obj)
    return obj


def compose_planner(name: str):
    """A planner variant's config, composed inside the running Hydra app."""
    from hydra import compose as hydra_compose
    from omegaconf import OmegaConf

    return OmegaConf.to_object(hydra_compose(config_name="config", overrides=[f"planner={name}"])).planner


def hydra_app(fn):
    """``fn`` as a Hydra application over the package's configs."""
    import hydra

    return hydra.main(config_path=conf_dir(), config_name="config", version_base="1.3")(fn)
