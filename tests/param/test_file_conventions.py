"""Conventions of other tools' files and of older files of ours, through the plugins.

1. ``convention="pbrt"`` on ``equiarea_envmap``: a pbrt-v4 equal-area image (pbrt's
   mapping as tests/param/test_conventions.py writes it from pbrt's source) with pbrt's light
   transform as ``to_world`` returns what pbrt's ``ImageInfiniteLight::Le`` returns in
   pbrt's world; without the convention it does not; other plugins refuse it;
2. paraboloid files: written now with ``mi_envmap_paraboloid_faces = camera``; a file of
   mi-envmap 0.1.0 (our header without that attribute, faces mirrored as Heidrich &
   Seidel's formulas put them) reads mirrored back, with one warning naming the file,
   so that the emitter shows the world the file was baked from; the same texels claimed
   as camera faces show it mirrored; an unknown value is refused.
"""

from __future__ import annotations

import warnings

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap import io
from mi_envmap.errors import InputError, InputWarning
from mi_envmap.param.equiarea import PBRT_TO_WORLD
from mi_envmap.param.paraboloid import FACES_CAMERA, HEADER_FACES
from mi_envmap.mitsuba.scene import load_dict
from test_conventions import pbrt_le, pbrt_sphere_to_square, to_vec, unit_directions


pytestmark = pytest.mark.usefixtures("registered")


def radiance(em, w: np.ndarray) -> np.ndarray:
    si = dr.zeros(mi.SurfaceInteraction3f, len(w))
    si.wi = -to_vec(w)
    return np.array(em.eval(si)).T


# 1. pbrt-v4 equal-area images ----------------------------------------------------------------
def test_1_pbrt_convention_renders_as_pbrt(tmp_path):
    n = 16
    image = np.random.default_rng(7).uniform(0.1, 1.0, size=(n, n, 3)).astype(np.float32)
    path = tmp_path / "pbrt_sky.exr"
    io.write_image(path, image)  # as pbrt's imgtool writes it: a plain N x N image
    light_to_world = np.array(mi.ScalarTransform4f().rotate([0, 0, 1], 30.0).rotate([1, 0, 0], 20.0).matrix,
                              dtype=np.float64)
    w = unit_directions(5000, 8)  # pbrt world directions
    local = w @ light_to_world[:3, :3]  # pbrt's Le looks up the light frame: R^-1 w
    uv = pbrt_sphere_to_square(local) * n
    keep = np.all(np.abs(uv - np.round(uv)) > 0.05, axis=1)  # nearest lookups may differ at texel edges
    w, local = w[keep], local[keep]
    expected = pbrt_le(image, local)

    def emitter(**props):
        return load_dict({"type": "equiarea_envmap", "filename": str(path), "filter": "nearest",
                          "to_world": mi.ScalarTransform4f(light_to_world), **props})

    assert np.array_equal(radiance(emitter(convention="pbrt"), w), expected)
    # the recipe it stands for: PBRT_TO_WORLD on the right of pbrt's light transform
    recipe = load_dict({"type": "equiarea_envmap", "filename": str(path), "filter": "nearest",
                        "to_world": mi.ScalarTransform4f(light_to_world @ PBRT_TO_WORLD)})
    assert np.array_equal(radiance(recipe, w), expected)
    # negative control: the image in our own frame
    assert np.mean(np.all(radiance(emitter(), w) == expected, axis=1)) < 0.25


def test_1b_convention_is_checked():
    with pytest.raises(InputError) as e:
        load_dict({"type": "latlong_envmap", "source": "builtin:test", "resolution": 4, "convention": "pbrt"})
    assert str(e.value) == "latlong_envmap: unknown convention 'pbrt'; choose one of: mitsuba"
    with pytest.raises(InputError, match="equiarea_envmap: unknown convention 'PBRT'; choose one of: mitsuba, pbrt"):
        load_dict({"type": "equiarea_envmap", "source": "builtin:test", "resolution": 4, "convention": "PBRT"})


# 2. paraboloid files, old and new ---------------------------------------------------------
def colour(d: np.ndarray) -> np.ndarray:
    """A smooth world with no mirror symmetry: (K, 3) directions -> (K, 3) radiance."""
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    return np.stack([1.0 + 0.8 * x + 0.3 * z, 1.0 + 0.6 * y * x + 0.5 * z, 1.2 + 0.7 * np.sin(2 * x + z) * y], axis=1)


def old_paraboloid_texels(n: int) -> np.ndarray:
    """The world as mi-envmap 0.1.0 baked it: Heidrich & Seidel's faces, front
    (x, y) = (d_x, d_y) / (1 + d_z), back (-d_x, d_y) / (1 - d_z), u = (x + 1)/2,
    v = (1 - y)/2, each texel the colour at its centre's direction."""
    c = (np.arange(n) + 0.5) / n
    u, v = np.meshgrid(c, c)
    x, y = 2 * u - 1, 1 - 2 * v
    r2 = x * x + y * y
    faces = []
    for sign in (1.0, -1.0):  # front, back
        d = np.stack([sign * 2 * x, 2 * y, sign * (1 - r2)], axis=-1) / (1 + r2)[..., None]
        faces.append(colour(d.reshape(-1, 3)).reshape(n, n, 3))
    return np.stack(faces).astype(np.float32)


def write_old_file(path, texels, **extra):
    image = io.pack_layout("paraboloid", "side-by-side", texels)[0]
    io.write_image(path, image, {io.HEADER_PARAMETERIZATION: "paraboloid", io.HEADER_LAYOUT: "side-by-side", **extra})


def rel_rms(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


def test_2_files_written_now_record_camera_faces(tmp_path):
    texels = old_paraboloid_texels(8)
    for layout in ("side-by-side", "faces"):
        written = io.write_map(tmp_path / f"now_{layout}.exr", "paraboloid", texels, layout=layout)
        for path in written:
            assert io.read_image_and_header(path)[1][HEADER_FACES] == FACES_CAMERA
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no warning: read as written
            assert np.array_equal(io.read_map(written[0]).texels, texels)


def test_2b_old_paraboloid_file_is_mirrored_back_with_one_warning(tmp_path):
    n = 32
    old = tmp_path / "old.exr"
    write_old_file(old, old_paraboloid_texels(n))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        em = mi.load_dict({"type": "paraboloid_envmap", "filename": str(old)})
    ours = [w for w in seen if issubclass(w.category, InputWarning)]
    assert len(ours) == 1 and str(ours[0].message).startswith(f"{old}: a paraboloid map written by mi-envmap 0.1.0")
    w = unit_directions(4000, 9)
    truth = colour(w)
    assert rel_rms(radiance(em, w), truth) < 0.01  # seen: 0.00096 (mirrored: 0.56)
    # negative control: the same texels claimed as camera faces show the world mirrored
    claimed = tmp_path / "claimed.exr"
    write_old_file(claimed, old_paraboloid_texels(n), **{HEADER_FACES: FACES_CAMERA})
    assert rel_rms(radiance(mi.load_dict({"type": "paraboloid_envmap", "filename": str(claimed)}), w), truth) > 0.1
    # the rule holds for the map read as a mi.Bitmap (its metadata is the header) too
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        bitmap_em = mi.load_dict({"type": "paraboloid_envmap", "bitmap": mi.Bitmap(str(old))})
    assert np.array_equal(np.array(mi.traverse(bitmap_em)["data"]), np.array(mi.traverse(em)["data"]))
    del em, bitmap_em


def test_2b2_old_face_files_are_mirrored_back_too(tmp_path):
    texels = old_paraboloid_texels(8)
    for image, face in zip(io.pack_layout("paraboloid", "faces", texels), ("front", "back")):
        io.write_image(tmp_path / f"old_{face}.exr", image, {io.HEADER_PARAMETERIZATION: "paraboloid",
                                                               io.HEADER_LAYOUT: "faces", io.HEADER_FACE: face})
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        m = io.read_map(tmp_path / "old.exr")
    assert len([w for w in seen if issubclass(w.category, InputWarning)]) == 1
    assert np.array_equal(m.texels, texels[:, :, ::-1])


def test_2c_unknown_face_convention_is_refused(tmp_path):
    path = tmp_path / "odd.exr"
    write_old_file(path, old_paraboloid_texels(4), **{HEADER_FACES: "sideways"})
    with pytest.raises(InputError) as e:
        io.read_map(path)
    assert str(e.value) == f"{path}: unknown header attribute {HEADER_FACES} = 'sideways'; mi-envmap writes 'camera'"
