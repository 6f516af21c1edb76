"""What dynamic maps prove: a capture inside a uniformly emitting box is constant; the two
capture methods agree; a map captured at a mirror ball's centre reproduces the path-traced
ball there, and its error grows as the ball moves away (parallax); bad input is one error."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

import mi_envmap
from mi_envmap import io
from mi_envmap.optics.capture import capture, capture_point
from mi_envmap.errors import InputError
from mi_envmap.param import PARAMETERIZATIONS

ROOM = """<scene version="3.0.0">
  <integrator type="path"><integer name="max_depth" value="4"/></integrator>
  <sensor type="perspective">
    <float name="fov" value="25"/>
    <transform name="to_world"><lookat origin="0,0.2,5" target="0,0.2,0" up="0,1,0"/></transform>
    <film type="hdrfilm"><integer name="width" value="64"/><integer name="height" value="64"/>
      <rfilter type="box"/></film>
    <sampler type="independent"><integer name="sample_count" value="16"/></sampler>
  </sensor>
  <emitter type="constant"><rgb name="radiance" value="0.6, 0.7, 0.9"/></emitter>
  <shape type="rectangle">
    <transform name="to_world"><scale value="4"/><rotate x="1" angle="-90"/><translate y="-0.6"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.6, 0.4"/></bsdf>
  </shape>
  <shape type="sphere"><point name="center" x="-1.0" y="0" z="-0.8"/><float name="radius" value="0.5"/>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.8, 0.1, 0.1"/></bsdf></shape>
  <shape type="sphere"><point name="center" x="1.0" y="0.1" z="-0.6"/><float name="radius" value="0.45"/>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.1, 0.7, 0.2"/></bsdf></shape>
  <shape type="cube" id="box">
    <transform name="to_world"><scale value="0.35"/><translate x="0.2" y="0.9" z="-1.6"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.3, 0.9"/></bsdf></shape>
  {ball}
</scene>"""


def ball(offset=0.0, bsdf='<bsdf type="conductor"><string name="material" value="none"/></bsdf>',
         radius=0.3):
    """The mirror ball, moved by ``offset`` from the capture point (the origin) along +X."""
    return (f'<shape type="sphere" id="ball"><point name="center" x="{offset}" y="0" z="0"/>'
            f'<float name="radius" value="{radius}"/>{bsdf}</shape>')


def write(tmp_path, text, name="scene.xml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def render(path, spp=16, seed=0):
    return np.array(mi.render(mi_envmap.load_file(path), spp=spp, seed=seed), dtype=np.float64)


def rel_rms(a, b, mask=None):
    if mask is not None:
        a, b = a[mask], b[mask]
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


# 1. a closed box of uniform emission captures constant -----------------------------------------
GLOW_BOX = """<scene version="3.0.0">
  <shape type="cube"><boolean name="flip_normals" value="true"/>
    <transform name="to_world"><scale value="3"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0"/></bsdf>
    <emitter type="area"><rgb name="radiance" value="0.25, 0.5, 1.0"/></emitter></shape>
  <shape type="sphere" id="probe"><float name="radius" value="0.2"/><bsdf type="diffuse"/></shape>
</scene>"""


@pytest.mark.parametrize("name", list(PARAMETERIZATIONS))
def test_1_inside_a_glowing_box_the_capture_is_constant(tmp_path, name):
    point, scene = capture_point(write(tmp_path, GLOW_BOX), object_id="probe")
    env = capture(scene, point, name, resolution=8, spp=16)
    inside = env.param.texel_wholly_valid(env.resolution)
    assert np.allclose(env.texels[inside], [0.25, 0.5, 1.0], rtol=1e-4)
    # rim texels of the disc layouts: the mean over their part inside the disc, to noise
    rim = env.param.texel_valid(env.resolution) & ~inside
    if rim.any():
        assert np.allclose(env.texels[rim].mean(axis=0), [0.25, 0.5, 1.0], rtol=0.1)




def test_2_the_two_cube_methods_agree(tmp_path):
    """Six 90-degree renders and the texel sensor give the same cube map (to noise and
    to the per-texel difference of an area and a solid-angle mean)."""
    point, scene = capture_point(write(tmp_path, ROOM.format(ball=ball())), object_id="ball")
    passes = capture(scene, point, "cube", resolution=16, spp=256, method="cube-passes")
    texels = capture(scene, point, "cube", resolution=16, spp=256, method="texels")
    assert rel_rms(passes.texels, texels.texels) < 0.05
    # an upside-down or mirrored face would be far off
    flipped = texels.texels[:, ::-1]
    assert rel_rms(passes.texels, flipped) > 0.1


# 3. a capture at the ball's centre reproduces it there; parallax grows with distance -----------
CHECKER_ROOM = """<scene version="3.0.0">
  <integrator type="path"><integer name="max_depth" value="3"/></integrator>
  <sensor type="perspective">
    <float name="fov" value="50"/>
    <transform name="to_world"><lookat origin="0.1,0.2,0.7" target="0,0,0" up="0,1,0"/></transform>
    <film type="hdrfilm"><integer name="width" value="64"/><integer name="height" value="64"/>
      <rfilter type="box"/></film>
    <sampler type="independent"><integer name="sample_count" value="16"/></sampler>
  </sensor>
  <shape type="cube"><boolean name="flip_normals" value="true"/>
    <transform name="to_world"><scale value="2"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0"/></bsdf>
    <emitter type="area"><texture name="radiance" type="checkerboard">
      <rgb name="color0" value="0.1, 0.2, 0.6"/><rgb name="color1" value="1.0, 0.8, 0.3"/>
      <transform name="to_uv"><scale x="2" y="2"/></transform></texture></emitter></shape>
  {ball}
</scene>"""


def test_3_capture_reproduces_the_mirror_ball_and_parallax_grows(tmp_path):
    """A small mirror ball in a room of glowing checkered walls (no noise but the pixels'
    own): the map captured at its centre reproduces it there; moved away from that point,
    the reflection-mapped ball misses the parallax, more the farther it goes."""
    small = dict(radius=0.1)
    point, scene = capture_point(write(tmp_path, CHECKER_ROOM.format(ball=ball(**small))), object_id="ball")
    env = capture(scene, point, "cube", resolution=128, spp=16)
    map_path = tmp_path / "probe.exr"
    io.write_map(map_path, "cube", env.texels)
    mapped_bsdf = f'<bsdf type="reflectmap"><string name="filename" value="{map_path}"/></bsdf>'
    empty = render(write(tmp_path, CHECKER_ROOM.format(ball=""), "empty.xml"), spp=4)
    errors = []
    for x in (0.0, 0.1, 0.2, 0.3):
        real = render(write(tmp_path, CHECKER_ROOM.format(ball=ball(x, **small)), f"real_{x}.xml"))
        mapped = render(write(tmp_path, CHECKER_ROOM.format(ball=ball(x, mapped_bsdf, **small)),
                                    f"mapped_{x}.xml"))
        on_ball = np.abs(real - empty).max(axis=2) > 1e-3  # the ball's pixels
        errors.append(rel_rms(mapped, real, on_ball))
    assert errors[0] < 0.1  # at the capture point: only the map's resolution
    assert all(b > a for a, b in zip(errors, errors[1:])), errors


# 4. bad input --------------------------------------------------------------------------------
def test_4_bad_input(tmp_path):
    path = write(tmp_path, ROOM.format(ball=ball()))
    with pytest.raises(InputError, match="no object with id 'teapot'.*ball"):
        capture_point(path, object_id="teapot")
    with pytest.raises(InputError, match="outside the scene's bounds"):
        capture_point(path, at=(0.0, 50.0, 0.0))
    with pytest.raises(InputError, match="either"):
        capture_point(path)
    point, scene = capture_point(path, at=(0.0, 0.0, 0.0))
    with pytest.raises(InputError, match="unknown parameterization 'mercator'"):
        capture(scene, point, "mercator", 8)
    with pytest.raises(InputError, match="cube-passes method makes cube maps"):
        capture(scene, point, "sphere", 8, method="cube-passes")
    with pytest.raises(InputError, match="no such scene file"):
        capture_point(str(tmp_path / "missing.xml"), at=(0, 0, 0))
