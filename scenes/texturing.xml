<?xml version="1.0" encoding="utf-8"?>
<!--
    Texture atlas against cube map (issue 6): one smooth colour pattern of the
    direction from each object's centre (mi_envmap.texturing.pattern), put on a
    sphere and on a closed rounded box in two ways, at equal texel budgets:

      top row     (a) through a UV parameterization with seams (Mitsuba's bitmap):
                  sphere_uv  the sphere's own lat-long uv, 112 x 56 texels (poles along +-Y)
                  box_uv     a per-face atlas of the mesh, 3 x 2 charts of 30^2 with
                             1-texel gutters, 96 x 64 texels
      bottom row  (b) through cubemap_texture (object-space position from the centre):
                  sphere_cube, box_cube   a cube map of 6 x 32^2 texels

    Assets: scenes/texturing/, written by scripts/make_texturing_scene.py.
    Measure:   mi-envmap compare-texturing scenes/texturing.xml, option out: a folder
    Load in Python with mi_envmap.mitsuba.scene.load_file (registers cubemap_texture).
    Parameters (-D NAME=VALUE): spp, width, height; filter (of the cube maps: nearest,
    bilinear, mipmap) and seamless (false: each cube face filtered alone, clamped to
    its own edge, as before seamless cube-map filtering).
-->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="width" value="480"/>
    <default name="height" value="400"/>
    <default name="filter" value="bilinear"/>
    <default name="seamless" value="true"/>

    <!-- a white sky seen only through the objects: BSDF samples alone, so each pixel
         shows the texture (times the little the other objects occlude), without noise -->
    <integrator type="direct">
        <integer name="emitter_samples" value="0"/>
        <integer name="bsdf_samples" value="1"/>
        <boolean name="hide_emitters" value="true"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="36"/>
        <transform name="to_world">
            <lookat origin="3.2, 3.6, 8.5" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <emitter type="constant">
        <rgb name="radiance" value="1"/>
    </emitter>

    <!-- (a) the sphere's own uv: u = phi / 2 pi, v = theta / pi about its local z,
         turned to +Y; Mitsuba's default wrap mode (repeat) -->
    <shape type="sphere" id="sphere_uv">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <translate x="-1.3" y="1.2" z="0"/>
        </transform>
        <bsdf type="diffuse">
            <texture type="bitmap" name="reflectance">
                <string name="filename" value="texturing/sphere_latlong.exr"/>
                <boolean name="raw" value="true"/>
                <string name="filter_type" value="bilinear"/>
            </texture>
        </bsdf>
    </shape>

    <!-- (a) a per-face atlas: every box face its own chart, seams along the middle of
         the rounded edges -->
    <shape type="ply" id="box_uv">
        <string name="filename" value="texturing/rounded_box.ply"/>
        <transform name="to_world">
            <translate x="1.3" y="1.2" z="0"/>
        </transform>
        <bsdf type="diffuse">
            <texture type="bitmap" name="reflectance">
                <string name="filename" value="texturing/rounded_box_atlas.exr"/>
                <boolean name="raw" value="true"/>
                <string name="filter_type" value="bilinear"/>
                <string name="wrap_mode" value="clamp"/>
            </texture>
        </bsdf>
    </shape>

    <!-- (b) cube maps through the object-space position from the centre; the texture's
         to_world is the object's placement (the map is baked in world orientation) -->
    <shape type="sphere" id="sphere_cube">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <translate x="-1.3" y="-1.2" z="0"/>
        </transform>
        <bsdf type="diffuse">
            <texture type="cubemap_texture" name="reflectance">
                <string name="filename" value="texturing/pattern_cube.exr"/>
                <string name="filter" value="$filter"/>
                <boolean name="seamless" value="$seamless"/>
                <transform name="to_world">
                    <translate x="-1.3" y="-1.2" z="0"/>
                </transform>
            </texture>
        </bsdf>
    </shape>

    <shape type="ply" id="box_cube">
        <string name="filename" value="texturing/rounded_box.ply"/>
        <transform name="to_world">
            <translate x="1.3" y="-1.2" z="0"/>
        </transform>
        <bsdf type="diffuse">
            <texture type="cubemap_texture" name="reflectance">
                <string name="filename" value="texturing/pattern_cube.exr"/>
                <string name="filter" value="$filter"/>
                <boolean name="seamless" value="$seamless"/>
                <transform name="to_world">
                    <translate x="1.3" y="-1.2" z="0"/>
                </transform>
            </texture>
        </bsdf>
    </shape>
</scene>
