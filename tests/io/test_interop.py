"""Maps made by other tools load right: a py360convert cross shows the same world as
Mitsuba's envmap of the panorama it was made from."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap import io
from mi_envmap.maps.envmap import EnvMap, bake

py360convert = pytest.importorskip("py360convert")


def panorama(h=128):
    """A smooth but asymmetric lat-long panorama (no symmetry hides a mirror or a turn)."""
    def f(d):
        return mi.Color3f(1.0 + 0.8 * d.x + 0.3 * d.z, 1.0 + 0.6 * d.y * d.x + 0.5 * d.z,
                          1.2 + 0.7 * dr.sin(2.0 * d.x + d.z) * d.y)
    return bake(f, "latlong", h, samples=2).texels[0]


def rel_rms(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


def directions(n=20_000):
    v = np.random.default_rng(0).normal(size=(n, 3)).astype(np.float32)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return mi.Vector3f(v[:, 0], v[:, 1], v[:, 2])


def mitsuba_envmap(img, d):
    emitter = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(img)})
    si = dr.zeros(mi.SurfaceInteraction3f, dr.width(d))
    si.wi = -d
    return np.array(emitter.eval(si))


def test_1_py360convert_dice_cross_matches_mitsuba_envmap_without_rotation(tmp_path):
    """py360convert's 'dice' layout (U / L F R B / D) is our horizontal cross; loaded from a
    file with no flags, it agrees with Mitsuba's envmap of the same panorama, no rotation
    needed (the cube module's frame choice), and with our own lat-long -> cube bake."""
    img = panorama()
    dice = py360convert.e2c(img, face_w=64, cube_format="dice").astype(np.float32)
    path = tmp_path / "dice.exr"
    io.write_image(path, dice)
    loaded = io.read_map(path)
    assert (loaded.param, loaded.layout) == ("cube", "cross-h")
    theirs = EnvMap("cube", loaded.texels)
    d = directions()
    anchor = mitsuba_envmap(img, d)
    assert rel_rms(np.array(theirs.eval(d)), anchor) < 0.01
    ours = bake(EnvMap("latlong", img[None]), "cube", 64, samples=4)
    assert rel_rms(np.array(theirs.eval(d)), np.array(ours.eval(d))) < 0.01


def test_1b_a_mirrored_or_turned_cube_is_caught():
    """The same measure tells a mirror or a quarter turn apart (so test 1 can fail)."""
    img = panorama()
    tex = io.unpack_layout("cube", "cross-h",
                           [py360convert.e2c(img, face_w=64, cube_format="dice").astype(np.float32)])
    d = directions()
    anchor = mitsuba_envmap(img, d)
    mirrored = EnvMap("cube", tex, to_world=mi.ScalarTransform4f().scale([-1, 1, 1]))
    turned = EnvMap("cube", tex, to_world=mi.ScalarTransform4f().rotate([0, 1, 0], 90))
    assert rel_rms(np.array(mirrored.eval(d)), anchor) > 0.1
    assert rel_rms(np.array(turned.eval(d)), anchor) > 0.1
