<?xml version="1.0" encoding="utf-8"?>
<!--
    A glossy and a rough conductor side by side over a diffuse floor, under the sky:
      left   torus (scenes/meshes/torus.ply, made by scripts/make_scenes.py), gold,
             roughconductor alpha 0.05: a sharp, slightly blurred image of the sky and sun
      right  Mitsuba's built-in sphere, copper, roughconductor alpha 0.3: a wide lobe
             that reflection mapping reads from GGX-prefiltered maps (split sum)
    Lit by an equal-area map baked from builtin:sunsky (sun 30 degrees up).
    Render:   mi-envmap render scenes/glossy_objects.xml -o glossy.exr
    Compare:  mi-envmap compare scenes/glossy_objects.xml, option out: a folder
              (the README's Scenes section has the full line; the reflectmap mode
              turns each alpha into the reflectmap's roughness)
    Parameters (-D NAME=VALUE, or load_file(path, NAME=VALUE)):
      source  the environment (builtin:sunsky[?elevation=..&azimuth=..&turbidity=..],
              builtin:test or a map file); res: its face edge (even); spp, width, height.
-->
<scene version="3.0.0">
    <default name="source" value="builtin:sunsky"/>
    <default name="res" value="128"/>
    <default name="spp" value="64"/>
    <default name="width" value="384"/>
    <default name="height" value="256"/>

    <integrator type="path">
        <integer name="max_depth" value="6"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="30"/>
        <transform name="to_world">
            <lookat origin="0, 1.5, 7.5" target="0, 0.75, 0" up="0, 1, 0"/>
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

    <emitter type="equiarea_envmap">
        <string name="source" value="$source"/>
        <integer name="resolution" value="$res"/>
    </emitter>

    <shape type="ply" id="torus">
        <string name="filename" value="meshes/torus.ply"/>
        <transform name="to_world">
            <rotate x="1" angle="55"/>
            <rotate y="1" angle="-25"/>
            <translate x="-1.05" y="0.88" z="0"/>
        </transform>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.05"/>
        </bsdf>
    </shape>

    <shape type="sphere" id="ball">
        <point name="center" x="1.05" y="0.75" z="0"/>
        <float name="radius" value="0.75"/>
        <bsdf type="roughconductor">
            <string name="material" value="Cu"/>
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.3"/>
        </bsdf>
    </shape>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="60"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.45, 0.45, 0.42"/>
        </bsdf>
    </shape>
</scene>
