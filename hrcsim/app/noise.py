"""What libraries print that is not the user's business, turned into debug log records.

- ``mujoco.mjx.warp`` prints "Failed to import warp / mujoco_warp" on stdout when it is
  imported without NVIDIA Warp (hrcsim does not use Warp). An import hook runs that one
  module with stdout captured and logs what it printed at DEBUG (logger ``mujoco.mjx.warp``).
- PyOpenGL logs "No OpenGL_accelerate module loaded" at INFO, which Hydra's job logging
  shows; it becomes a DEBUG record.
- JAX logs its backend probing at INFO; matplotlib logs building its font cache (a first run) at INFO.

``hydra.verbose=true`` (or a DEBUG root logger) shows them again. Nothing here imports JAX
or MuJoCo: ``quiet()`` is called before they are.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import importlib.machinery
import io
import logging
import sys

PRINTS_AT_IMPORT = ("mujoco.mjx.warp",)  # modules that print on stdout when imported
INFO_AS_DEBUG = ("OpenGL.acceleratesupport",)  # loggers whose INFO records are debug detail
QUIETER = {"jax": logging.WARNING, "matplotlib": logging.WARNING}  # matplotlib: "generated new fontManager" on a first run


class _CapturingLoader(importlib.abc.Loader):
    """Runs another loader's module with stdout captured; what it printed goes to the debug log."""

    def __init__(self, inner, name: str):
        self.inner, self.name = inner, name

    def create_module(self, spec):
        return self.inner.create_module(spec)

    def exec_module(self, module) -> None:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            self.inner.exec_module(module)
        text = "; ".join(line.strip() for line in buf.getvalue().splitlines() if line.strip())
        if text:
            logging.getLogger(self.name).debug("printed at import: %s", text)


class _QuietImports(importlib.abc.MetaPathFinder):
    """Finds the modules of ``PRINTS_AT_IMPORT`` as the other finders do, with a capturing loader."""

    def find_spec(self, name, path, target=None):
        if name not in PRINTS_AT_IMPORT:
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path, target)
        if spec is None or spec.loader is None:
            return None
        spec.loader = _CapturingLoader(spec.loader, name)
        return spec


class _InfoAsDebug(logging.Filter):
    """An INFO record becomes a DEBUG one, kept only when its logger is enabled for DEBUG."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno != logging.INFO:
            return True
        record.levelno, record.levelname = logging.DEBUG, "DEBUG"
        return logging.getLogger(record.name).isEnabledFor(logging.DEBUG)


def quiet() -> None:
    """Install the hook and the filters (once per process; idempotent)."""
    if not any(isinstance(f, _QuietImports) for f in sys.meta_path):
        sys.meta_path.insert(0, _QuietImports())
    for name in INFO_AS_DEBUG:
        log = logging.getLogger(name)
        if not any(isinstance(f, _InfoAsDebug) for f in log.filters):
            log.addFilter(_InfoAsDebug())
    for name, level in QUIETER.items():
        logging.getLogger(name).setLevel(level)
