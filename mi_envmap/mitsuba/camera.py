"""The scene's camera seen from outside a render: its pixel angle and its pixel-centre rays.

What a rasterizer or a measurement needs of a Mitsuba sensor, in one place:

* :func:`pixel_angle`: the full angle of one pixel of a perspective camera at the image
  centre, ``2 tan(fov_x / 2) / width`` (rad), the width of the ray cone a pixel stands
  for (mip-map footprints of ``cubemap_texture``, ``polycube_texture``, ``reflectmap``);
* :func:`camera_rays`: one ray through the centre of every pixel, row by row (the
  directions a 1-spp render at pixel centres traces);
* :func:`camera_hits`: where those rays first hit the scene.
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

__all__ = ["pixel_angle", "camera_rays", "camera_hits"]


def pixel_angle(sensor) -> float:
    """Full angle (rad) of one pixel of a perspective sensor at the image centre.

    Parameters
    ----------
    sensor : mitsuba.Sensor

    Returns
    -------
    float
        ``2 tan(fov_x / 2) / width`` in (0, pi) for a sensor with a horizontal field of
        view (``x_fov``, as ``perspective`` and ``thinlens`` have), else 0.
    """
    params = mi.traverse(sensor)
    if "x_fov" not in params.keys():
        return 0.0
    fov = float(dr.ravel(params["x_fov"])[0])
    return 2.0 * math.tan(math.radians(fov) / 2.0) / int(sensor.film().crop_size()[0])


def camera_rays(sensor, differential: bool = False) -> tuple["mi.Ray3f", tuple[int, int]]:
    """One ray through the centre of every pixel of ``sensor``'s film (time 0, the
    middle of the wavelength range and of the aperture).

    Parameters
    ----------
    sensor : mitsuba.Sensor
    differential : bool
        Ray differentials to the neighbouring pixels' centres as well (a pixel's footprint).

    Returns
    -------
    (mi.Ray3f or mi.RayDifferential3f, (H, W))
        ``H * W`` rays, pixel ``(row, col)`` at index ``row * W + col``, and the film's
        crop size.
    """
    width, height = (int(c) for c in sensor.film().crop_size())
    row, col = np.mgrid[0:height, 0:width]
    centres = mi.Point2f(((col.ravel() + 0.5) / width).astype(np.float32),
                         ((row.ravel() + 0.5) / height).astype(np.float32))
    sample = sensor.sample_ray_differential if differential else sensor.sample_ray
    ray, _ = sample(0.0, 0.5, centres, mi.Point2f(0.5))
    return ray, (height, width)


def camera_hits(scene, sensor=None, flags=None):
    """The first hit of every pixel centre's ray (:func:`camera_rays`).

    Parameters
    ----------
    scene : mitsuba.Scene
    sensor : mitsuba.Sensor, optional
        Default: the scene's first.
    flags : mitsuba.RayFlags, optional
        What the surface interactions compute (default ``RayFlags.All``).

    Returns
    -------
    (mi.SurfaceInteraction3f, (H, W))
        One interaction per pixel, row by row (invalid where the ray misses), and the
        film's crop size.
    """
    ray, shape = camera_rays(sensor or scene.sensors()[0])
    flags = mi.RayFlags.All if flags is None else flags
    return scene.ray_intersect(ray, flags, False), shape
