"""Shared test helpers: configs composed through Hydra from the real ``conf/``."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from hrcsim import config
from hrcsim.pictures import render

# MuJoCo fixes its GL backend when it is first imported (by any test module):
# choose an offscreen one (EGL, else OSMesa) before that; test_render skips,
# with the reason, when there is none.
try:
    render.select_gl_backend()
except render.RenderError:
    pass


def compose_cfg(*overrides: str):
    """A typed run config from ``conf/`` with Hydra overrides.

    Tests get ``dynamics=event`` unless they name a backend: the default of
    ``conf/`` is mjx, which only the tests of the physics need (and pay for).
    """
    if not any(o.startswith(("dynamics=", "dynamics/")) for o in overrides):
        overrides = ("dynamics=event", *overrides)
    config.register()
    with initialize_config_dir(config_dir=config.conf_dir(), version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(overrides))
    return OmegaConf.to_object(cfg)


@pytest.fixture
def cfg_factory():
    return compose_cfg
