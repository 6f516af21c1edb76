<?xml version="1.0" encoding="utf-8"?>
<!--
    Parallax and dynamic maps: a mirror sphere ("mirror", radius 0.8) well away from the
    centre of an enclosed room, 6 x 3 x 6 (x, z in [-3, 3], y in [0, 3]), with coloured
    diffuse walls (red left, green right, blue front, white back and ceiling, wood
    floor), a few diffuse objects, a ceiling light (area emitter) and a window in the
    right wall (x = 3) through which the sky and the sun come in.
    The mirror reflects the room, which no environment map made at infinity holds: the
    reflectmap mode (the sky's map) misses the walls altogether; the dynamic mode
    captures the room from the sphere's centre and gets them, up to the parallax
    between that centre and each surface point (largest for the nearby objects).
    compare needs an environment at the top level: the lat-long map of builtin:sunsky
    outside, over a grey ground, seen and lighting through the window (sun 50 degrees
    up, azimuth 120: it falls through the window onto the floor beside the mirror,
    which reflects the sunlit patch but never sees the sun itself, so that what a
    captured map gets wrong is parallax, not a sun smeared over one texel).
    Render:   mi-envmap render scenes/room_parallax.xml -o room.exr
    Compare:  mi-envmap compare scenes/room_parallax.xml, option out: a folder, with
              modes reflectmap and dynamic (the README's Scenes section has the line)
    Parameters (-D NAME=VALUE, or load_file(path, NAME=VALUE)):
      source  the sky outside (builtin:sunsky[?...], builtin:test or a map file);
      res     its rows (lat-long: res x 2 res);  spp, width, height;  depth  path length
      light   radiance of the ceiling light
-->
<scene version="3.0.0">
    <default name="source" value="builtin:sunsky?elevation=50&amp;azimuth=120"/>
    <default name="res" value="128"/>
    <default name="spp" value="64"/>
    <default name="width" value="384"/>
    <default name="height" value="256"/>
    <default name="depth" value="6"/>
    <default name="light" value="8"/>

    <integrator type="path">
        <integer name="max_depth" value="$depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="62"/>
        <transform name="to_world">
            <lookat origin="-1.2, 1.7, 2.7" target="0.7, 0.9, -1.2" up="0, 1, 0"/>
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

    <emitter type="latlong_envmap">
        <string name="source" value="$source"/>
        <integer name="resolution" value="$res"/>
    </emitter>

    <bsdf type="diffuse" id="white"><rgb name="reflectance" value="0.72, 0.72, 0.7"/></bsdf>
    <bsdf type="diffuse" id="red"><rgb name="reflectance" value="0.7, 0.12, 0.1"/></bsdf>
    <bsdf type="diffuse" id="green"><rgb name="reflectance" value="0.12, 0.55, 0.18"/></bsdf>
    <bsdf type="diffuse" id="blue"><rgb name="reflectance" value="0.15, 0.25, 0.65"/></bsdf>
    <bsdf type="diffuse" id="wood"><rgb name="reflectance" value="0.55, 0.38, 0.22"/></bsdf>
    <bsdf type="diffuse" id="yellow"><rgb name="reflectance" value="0.8, 0.65, 0.1"/></bsdf>

    <!-- the room: one-sided rectangles facing inwards; the right wall is four pieces
         around the window (z in [-1.6, 0.6], y in [1, 2.4]) -->
    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale x="3" y="3"/>
            <rotate x="1" angle="-90"/>
            <translate x="0" y="0" z="0"/>
        </transform>
        <ref id="wood"/>
    </shape>
    <shape type="rectangle" id="ceiling">
        <transform name="to_world">
            <scale x="3" y="3"/>
            <rotate x="1" angle="90"/>
            <translate x="0" y="3" z="0"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="back_wall">
        <transform name="to_world">
            <scale x="3" y="1.5"/>
            <translate x="0" y="1.5" z="-3"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="front_wall">
        <transform name="to_world">
            <scale x="3" y="1.5"/>
            <rotate y="1" angle="180"/>
            <translate x="0" y="1.5" z="3"/>
        </transform>
        <ref id="blue"/>
    </shape>
    <shape type="rectangle" id="left_wall">
        <transform name="to_world">
            <scale x="3" y="1.5"/>
            <rotate y="1" angle="90"/>
            <translate x="-3" y="1.5" z="0"/>
        </transform>
        <ref id="red"/>
    </shape>
    <shape type="rectangle" id="right_wall_below">
        <transform name="to_world">
            <scale x="3" y="0.5"/>
            <rotate y="1" angle="-90"/>
            <translate x="3" y="0.5" z="0"/>
        </transform>
        <ref id="green"/>
    </shape>
    <shape type="rectangle" id="right_wall_above">
        <transform name="to_world">
            <scale x="3" y="0.3"/>
            <rotate y="1" angle="-90"/>
            <translate x="3" y="2.7" z="0"/>
        </transform>
        <ref id="green"/>
    </shape>
    <shape type="rectangle" id="right_wall_back">
        <transform name="to_world">
            <scale x="0.7" y="0.7"/>
            <rotate y="1" angle="-90"/>
            <translate x="3" y="1.7" z="-2.3"/>
        </transform>
        <ref id="green"/>
    </shape>
    <shape type="rectangle" id="right_wall_front">
        <transform name="to_world">
            <scale x="1.2" y="0.7"/>
            <rotate y="1" angle="-90"/>
            <translate x="3" y="1.7" z="1.8"/>
        </transform>
        <ref id="green"/>
    </shape>

    <shape type="rectangle" id="ceiling_light">
        <transform name="to_world">
            <scale x="0.6" y="0.6"/>
            <rotate x="1" angle="90"/>
            <translate x="-0.6" y="2.99" z="0"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0"/></bsdf>
        <emitter type="area">
            <rgb name="radiance" value="$light"/>
        </emitter>
    </shape>

    <!-- outside: the ground, under the room's floor -->
    <shape type="rectangle" id="ground">
        <transform name="to_world">
            <scale value="60"/>
            <rotate x="1" angle="-90"/>
            <translate y="-0.01"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.35"/></bsdf>
    </shape>

    <!-- furniture -->
    <shape type="cube" id="crate">
        <transform name="to_world">
            <scale x="0.45" y="0.45" z="0.45"/>
            <rotate y="1" angle="25"/>
            <translate x="-1.7" y="0.45" z="-1.6"/>
        </transform>
        <ref id="yellow"/>
    </shape>
    <shape type="cube" id="pillar">
        <transform name="to_world">
            <scale x="0.3" y="0.9" z="0.3"/>
            <translate x="0.2" y="0.9" z="-2.4"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="sphere" id="ball">
        <point name="center" x="-0.6" y="0.35" z="-0.4"/>
        <float name="radius" value="0.35"/>
        <ref id="blue"/>
    </shape>

    <!-- the mirror, off centre (the room's centre is (0, 1.5, 0)) -->
    <shape type="sphere" id="mirror">
        <point name="center" x="1.5" y="0.8" z="-1.2"/>
        <float name="radius" value="0.8"/>
        <bsdf type="conductor">
            <string name="material" value="none"/>
        </bsdf>
    </shape>
</scene>
