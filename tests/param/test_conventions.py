"""Conventions that other tools' files and cameras fix.

1. pbrt-v4's equal-area images: pbrt's own square <-> sphere pair (written here from
   its description in pbrt-v4's src/pbrt/util/math.cpp, with exact trigonometry) is
   ours with y and z exchanged, texel for texel; an ``equiarea_envmap`` of pbrt's image
   with ``to_world = PBRT_TO_WORLD`` returns what pbrt's ``ImageInfiniteLight::Le``
   returns, and the usual z-up to y-up rotation in its place shows a mirrored world;
2. each dual paraboloid face is what a Mitsuba camera at the centre looking along the
   face's axis (+Y up) renders, its right on the right; the mirrored face is not;
3. Debevec's light probes: a mirror-ball photograph warped radially from r = sin(θ/2) to
   r = θ/π loads in ``angular_envmap`` as the photograph loads in ``sphere_envmap``; the
   photograph itself, or the warp mirrored, does not.
"""

from __future__ import annotations

import gc

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap import io
from mi_envmap.maps.envmap import bake
from mi_envmap.param import get
from mi_envmap.param.equiarea import PBRT_TO_WORLD
from mi_envmap.mitsuba.registry import register
from mi_envmap.mitsuba.scene import load_dict


# pbrt-v4's equal-area mapping (Clarberg), float64 and exact trigonometry -------------------
def pbrt_square_to_sphere(uv: np.ndarray) -> np.ndarray:
    """pbrt-v4's EqualAreaSquareToSphere: (K, 2) uv in [0, 1]^2 -> (K, 3), +Z the pole."""
    u, v = 2.0 * uv[:, 0] - 1.0, 2.0 * uv[:, 1] - 1.0
    au, av = np.abs(u), np.abs(v)
    signed_distance = 1.0 - (au + av)
    r = 1.0 - np.abs(signed_distance)
    phi = np.where(r == 0.0, 1.0, (av - au) / np.where(r == 0.0, 1.0, r) + 1.0) * (np.pi / 4.0)
    z = np.copysign(1.0 - r * r, signed_distance)
    sin_theta = r * np.sqrt(np.maximum(2.0 - r * r, 0.0))
    return np.stack([np.copysign(np.cos(phi), u) * sin_theta, np.copysign(np.sin(phi), v) * sin_theta, z], axis=1)


def pbrt_sphere_to_square(d: np.ndarray) -> np.ndarray:
    """pbrt-v4's EqualAreaSphereToSquare (its atan polynomial replaced by atan): (K, 3) unit
    directions -> (K, 2) uv."""
    x, y, z = np.abs(d[:, 0]), np.abs(d[:, 1]), np.abs(d[:, 2])
    r = np.sqrt(np.maximum(1.0 - z, 0.0))
    a, b = np.maximum(x, y), np.minimum(x, y)
    phi = np.arctan(np.where(a == 0.0, 0.0, b / np.where(a == 0.0, 1.0, a))) * (2.0 / np.pi)
    phi = np.where(x < y, 1.0 - phi, phi)
    v = phi * r
    u = r - v
    south = d[:, 2] < 0.0
    u, v = np.where(south, 1.0 - v, u), np.where(south, 1.0 - u, v)
    u, v = np.copysign(u, d[:, 0]), np.copysign(v, d[:, 1])
    return np.stack([0.5 * (u + 1.0), 0.5 * (v + 1.0)], axis=1)


def unit_directions(n: int, seed: int) -> np.ndarray:
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def to_vec(a: np.ndarray) -> mi.Vector3f:
    a = np.asarray(a, dtype=np.float32)
    return mi.Vector3f(a[:, 0], a[:, 1], a[:, 2])


def to_np(v) -> np.ndarray:
    return np.stack([np.array(c, dtype=np.float64) for c in (v.x, v.y, v.z)], axis=1)


SWAP_YZ = PBRT_TO_WORLD[:3, :3]


# 1. pbrt-v4 equal-area images ----------------------------------------------------------------
def test_1_pbrt_equal_area_pair_is_ours_with_y_and_z_exchanged():
    p = get("equiarea")
    rng = np.random.default_rng(1)
    uv = rng.random((20_000, 2))
    pbrt_d = pbrt_square_to_sphere(uv)
    ours = to_np(p.map_to_direction(dr.zeros(mi.UInt32, len(uv)), mi.Point2f(uv[:, 0], uv[:, 1])))
    assert np.abs(ours @ SWAP_YZ.T - pbrt_d).max() < 2e-6
    w = unit_directions(20_000, 2)  # pbrt light-frame directions
    _, ours_uv = p.direction_to_map(to_vec(w @ SWAP_YZ.T))  # SWAP_YZ is its own inverse
    assert np.abs(np.stack([np.array(ours_uv.x), np.array(ours_uv.y)], axis=1) - pbrt_sphere_to_square(w)).max() < 2e-6
    # the exchange is a mirror: no rotation can stand in for it
    assert np.linalg.det(SWAP_YZ) == pytest.approx(-1.0)


def pbrt_le(image: np.ndarray, w: np.ndarray) -> np.ndarray:
    """pbrt-v4's ImageInfiniteLight::Le with an identity light transform: the nearest
    pixel at EqualAreaSphereToSquare(w); row 0 of the image at v = 0."""
    n = image.shape[0]
    uv = pbrt_sphere_to_square(w)
    col = np.clip((uv[:, 0] * n).astype(int), 0, n - 1)
    row = np.clip((uv[:, 1] * n).astype(int), 0, n - 1)
    return image[row, col]


def test_1b_pbrt_image_loads_texel_for_texel_with_the_mirror_and_not_with_a_rotation(tmp_path):
    register()
    n = 16
    image = np.random.default_rng(3).uniform(0.1, 1.0, size=(n, n, 3)).astype(np.float32)
    path = tmp_path / "pbrt_equiarea.exr"
    io.write_image(path, image)  # as pbrt's imgtool writes it: a plain N x N image
    w = unit_directions(5000, 4)
    # keep directions at least 0.05 texel away from texel edges (nearest lookups may differ there)
    uv = pbrt_sphere_to_square(w) * n
    away = np.all(np.abs(uv - np.round(uv)) > 0.05, axis=1)
    w = w[away]
    expected = pbrt_le(image, w)

    def looked_up(to_world):
        em = load_dict({"type": "equiarea_envmap", "filename": str(path), "filter": "nearest",
                        "to_world": mi.ScalarTransform4f(to_world)})
        si = dr.zeros(mi.SurfaceInteraction3f, len(w))
        si.wi = -to_vec(w)
        out = np.array(em.eval(si)).T
        del em
        gc.collect()
        return out

    assert np.array_equal(looked_up(PBRT_TO_WORLD), expected)
    # negative control: the usual z-up -> y-up import, a rotation about x, either way
    for angle in (-90.0, 90.0):
        turned = np.array(mi.ScalarTransform4f().rotate([1, 0, 0], angle).matrix)
        assert np.mean(np.all(looked_up(turned) == expected, axis=1)) < 0.25  # seen: 13 %


# 2. dual paraboloid faces as a camera sees them ----------------------------------------------
def smooth_panorama(rows=64):
    """A lat-long panorama of a smooth function with no mirror symmetry."""
    def f(d):
        return mi.Color3f(1.0 + 0.8 * d.x + 0.3 * d.z, 1.0 + 0.6 * d.y * d.x + 0.5 * d.z,
                          1.2 + 0.7 * dr.sin(2.0 * d.x + d.z) * d.y)
    return bake(f, "latlong", rows, samples=2).texels[0]


def camera_view(panorama: np.ndarray, forward, size=24) -> np.ndarray:
    """Mitsuba's stock envmap of the panorama as a 90-degree perspective camera at the
    origin looking along ``forward`` with +Y up renders it (H, W, 3)."""
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "path", "max_depth": 1},
        "sensor": {"type": "perspective", "fov": 90.0,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 0], target=list(forward), up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": 16}},
        "env": {"type": "envmap", "bitmap": mi.Bitmap(panorama)}})
    img = np.array(mi.render(scene, seed=0), dtype=np.float64)
    del scene
    gc.collect()
    return img


def face_as_seen(env, face: int, size=24, mirrored=False) -> np.ndarray:
    """The paraboloid face resampled onto the camera's pixels by the radial relation
    alone: a pixel at image-plane point (X right, Y up) sees the direction at angle
    atan |(X, Y)| from the axis, which the face holds at radius tan(angle / 2) along the
    same image direction, if the face is the camera's view."""
    c = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    x_img, y_img = np.meshgrid(c, -c)  # fov 90: the image plane spans [-1, 1]^2
    k = 1.0 / (1.0 + np.sqrt(1.0 + x_img ** 2 + y_img ** 2))
    x, y = x_img * k * (-1.0 if mirrored else 1.0), y_img * k
    uv = mi.Point2f((x.ravel() + 1.0) * 0.5, (1.0 - y.ravel()) * 0.5)
    out = env.lookup_map(dr.full(mi.UInt32, face, size * size), uv)
    return np.array(out, dtype=np.float64).T.reshape(size, size, 3)


def rel_rms(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


@pytest.mark.parametrize("face,forward", [(0, (0, 0, 1)), (1, (0, 0, -1))], ids=["front", "back"])
def test_2_paraboloid_face_is_the_view_of_a_camera_at_the_centre(face, forward):
    panorama = smooth_panorama()
    source = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(panorama)})
    env = bake(source, "paraboloid", 64, samples=4)
    del source
    photo = camera_view(panorama, forward)
    assert rel_rms(face_as_seen(env, face), photo) < 0.01
    # negative control: the mirror image (Heidrich & Seidel's own formulas) is far off
    assert rel_rms(face_as_seen(env, face, mirrored=True), photo) > 0.1


# 3. angular maps (light probes) are mirror balls warped radially ------------------------------
def smooth_function(d):
    """Radiance with no symmetry about the map axes."""
    return mi.Color3f(1.0 + 0.8 * d.x + 0.3 * d.z, 1.0 + 0.6 * d.y * d.x + 0.5 * d.z,
                      1.2 + 0.7 * dr.sin(2.0 * d.x + d.z) * d.y)


def bilinear_numpy(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear sample of an (N, N, 3) image at uv (texel i centred at (i + 1/2) / N)."""
    n = img.shape[0]
    x = np.clip(u * n - 0.5, 0.0, n - 1.0)
    y = np.clip(v * n - 0.5, 0.0, n - 1.0)
    x0, y0 = np.minimum(np.floor(x).astype(int), n - 2), np.minimum(np.floor(y).astype(int), n - 2)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    return ((img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx) * (1 - fy)
            + (img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx) * fy)


def light_probe_of(photo: np.ndarray, law=lambda theta: np.sin(theta / 2.0), mirror=1.0) -> np.ndarray:
    """The angular map (N x N) of a mirror-ball photograph: its texel at disc radius r
    (angle θ = π r) reads the photograph at radius law(θ), same image direction."""
    n = photo.shape[0]
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    x, y = np.meshgrid(c, -c)  # disc coordinates, +Y up: row 0 on top
    r = np.hypot(x, y)
    k = np.where(r > 0.0, law(np.pi * np.minimum(r, 1.0)) / np.maximum(r, 1e-12), 0.5)
    probe = bilinear_numpy(photo, 0.5 * (mirror * x * k + 1.0), 0.5 * (1.0 - y * k))
    return np.where((r <= 1.0)[..., None], probe, 0.0).astype(np.float32)


def test_3_light_probe_is_the_mirror_ball_warped_radially(tmp_path):
    register()
    n = 256
    photo = bake(smooth_function, "sphere", n, samples=2).texels[0]
    w = unit_directions(20000, 8)
    w = w[w[:, 2] > -np.cos(np.radians(15.0))]  # the rim of both is the one direction behind

    def radiance(name, image):
        path = tmp_path / f"{name}.exr"
        io.write_image(path, image)
        em = load_dict({"type": f"{name}_envmap", "filename": str(path)})
        si = dr.zeros(mi.SurfaceInteraction3f, len(w))
        si.wi = -to_vec(w)
        out = np.array(em.eval(si), dtype=np.float64).T
        del em
        gc.collect()
        return out

    ball = radiance("sphere", photo)
    assert rel_rms(radiance("angular", light_probe_of(photo)), ball) < 2e-3
    # negative controls: the photograph taken for a light probe, and the warp mirrored
    assert rel_rms(radiance("angular", photo), ball) > 0.05
    assert rel_rms(radiance("angular", light_probe_of(photo, mirror=-1.0)), ball) > 0.05
