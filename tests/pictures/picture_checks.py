"""Shared by the picture tests: an offscreen GL context (or a skip saying why), MP4 decoding."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hrcsim.pictures import render


@pytest.fixture(scope="module")
def gl():
    try:
        backend = render.select_gl_backend()
        import mujoco

        ctx = mujoco.GLContext(8, 8)
        ctx.make_current()
        ctx.free()
    except (render.RenderError, Exception) as exc:  # noqa: BLE001 - any GL failure means: cannot test here
        pytest.skip(f"no offscreen GL backend for MuJoCo can be created here: {exc}")
    return backend


def decode_mp4(path) -> tuple[int, tuple[int, int]]:
    """(frames decoded, (width, height) of every frame) of an MP4, read back through imageio's ffmpeg."""
    import imageio.v2 as iio

    sizes = set()
    n = 0
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
        r = iio.get_reader(path, format="FFMPEG")
    with r:
        assert r.get_meta_data()["codec"] == "h264"
        for frame in r:
            a = np.asarray(frame)
            assert a.ndim == 3 and a.shape[2] == 3 and a.std() > 0
            sizes.add((a.shape[1], a.shape[0]))
            n += 1
    assert len(sizes) == 1, sizes
    return n, sizes.pop()
