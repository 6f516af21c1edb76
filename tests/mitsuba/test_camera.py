"""What mi_envmap.mitsuba.camera proves: the pixel angle of a perspective camera (none for an
orthographic one); one ray through every pixel centre, row by row, top row first, left
column first (on a film that is not square, so that a transposed grid fails); the first
hits of those rays."""

from __future__ import annotations

import math

import mitsuba as mi
import numpy as np
import pytest

from mi_envmap.mitsuba.camera import camera_hits, camera_rays, pixel_angle

W, H, FOV = 12, 8, 40.0


def _sensor(kind="perspective"):
    props = {"type": kind, "to_world": mi.ScalarTransform4f().look_at([0, 0, 0], [0, 0, -1], [0, 1, 0]),
             "film": {"type": "hdrfilm", "width": W, "height": H}}
    if kind == "perspective":
        props["fov"] = FOV
    return mi.load_dict(props)


# 1. 2 tan(fov_x / 2) / width for a perspective camera, 0 for an orthographic one.
def test_1_pixel_angle():
    assert pixel_angle(_sensor()) == pytest.approx(2 * math.tan(math.radians(FOV / 2)) / W, rel=1e-6)
    assert pixel_angle(_sensor("orthographic")) == 0.0


# 2. Pixel (row, col) at index row * W + col; its ray through the pixel centre.
def test_2_one_ray_through_each_pixel_centre():
    ray, shape = camera_rays(_sensor())
    assert shape == (H, W)
    d = np.array(ray.d, dtype=np.float64).T.reshape(H, W, 3)
    t = math.tan(math.radians(FOV / 2))
    col = (np.arange(W) + 0.5) / W * 2 - 1                      # -1 left .. 1 right
    row = 1 - (np.arange(H) + 0.5) / H * 2                      # 1 top .. -1 bottom
    np.testing.assert_allclose(d[..., 0] / -d[..., 2], np.broadcast_to(col * t, (H, W)), atol=1e-5)
    np.testing.assert_allclose(d[..., 1] / -d[..., 2], np.broadcast_to(row[:, None] * t * H / W, (H, W)),
                               atol=1e-5)


# 3. The first hits: a rectangle in the left half of the view is hit by the left columns only.
def test_3_first_hits():
    scene = mi.load_dict({"type": "scene", "sensor": _sensor(), "wall": {
        "type": "rectangle", "to_world": mi.ScalarTransform4f().translate([-1.0, 0.0, -2.0])}})
    si, shape = camera_hits(scene)
    hit = np.array(si.is_valid(), dtype=bool).reshape(shape)
    x = ((np.arange(W) + 0.5) / W * 2 - 1) * math.tan(math.radians(FOV / 2)) * 2.0  # at z = -2
    assert np.array_equal(hit.any(axis=0), x < 0.0) and hit[:, x < 0].all()
