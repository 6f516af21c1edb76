<?xml version="1.0" encoding="utf-8"?>
<!--
    Inter-reflection: four conductors close together on a checkered floor, each seen in
    the others (and in the others' reflections of it):
      mirror   a perfect mirror sphere (conductor, material none), in the middle
      gold     a smaller gold sphere (conductor Au), front left
      copper   a copper sphere (conductor Cu), front right
      box      a silver rounded box (scenes/meshes/rounded_box.ply, made by
               scripts/make_scenes.py; roughconductor Ag, alpha 0.02), behind
    Lit by an octahedral map baked from builtin:sunsky. The path-traced ground truth
    shows every object in every other; a reflection map (environment only) shows none
    of them, a dynamic map captured from each object's centre shows them, with the
    parallax of one centre per object. Every shiny shape has an id (the dynamic mode
    captures from each).
    Render:   mi-envmap render scenes/interreflection.xml -o interreflection.exr
    Compare:  mi-envmap compare scenes/interreflection.xml, option out: a folder, with
              modes reflectmap and dynamic (the README's Scenes section has the line)
    Parameters (-D NAME=VALUE, or load_file(path, NAME=VALUE)):
      source  the environment (builtin:sunsky[?...], builtin:test or a map file);
      res     its face edge (even);  spp, width, height;  depth  path length limit
-->
<scene version="3.0.0">
    <default name="source" value="builtin:sunsky"/>
    <default name="res" value="128"/>
    <default name="spp" value="64"/>
    <default name="width" value="384"/>
    <default name="height" value="256"/>
    <default name="depth" value="8"/>

    <integrator type="path">
        <integer name="max_depth" value="$depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="34"/>
        <transform name="to_world">
            <lookat origin="0.4, 2.2, 6.2" target="0, 0.55, -0.2" up="0, 1, 0"/>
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

    <emitter type="octahedral_envmap">
        <string name="source" value="$source"/>
        <integer name="resolution" value="$res"/>
    </emitter>

    <shape type="sphere" id="mirror">
        <point name="center" x="0" y="0.75" z="-0.3"/>
        <float name="radius" value="0.75"/>
        <bsdf type="conductor">
            <string name="material" value="none"/>
        </bsdf>
    </shape>

    <shape type="sphere" id="gold">
        <point name="center" x="-1.2" y="0.5" z="0.5"/>
        <float name="radius" value="0.5"/>
        <bsdf type="conductor">
            <string name="material" value="Au"/>
        </bsdf>
    </shape>

    <shape type="sphere" id="copper">
        <point name="center" x="1.15" y="0.45" z="0.6"/>
        <float name="radius" value="0.45"/>
        <bsdf type="conductor">
            <string name="material" value="Cu"/>
        </bsdf>
    </shape>

    <shape type="ply" id="box">
        <string name="filename" value="meshes/rounded_box.ply"/>
        <transform name="to_world">
            <rotate y="1" angle="30"/>
            <translate x="0.9" y="0.5" z="-1.7"/>
        </transform>
        <bsdf type="roughconductor">
            <string name="material" value="Ag"/>
            <float name="alpha" value="0.02"/>
        </bsdf>
    </shape>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="60"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse">
            <texture type="checkerboard" name="reflectance">
                <rgb name="color0" value="0.15"/>
                <rgb name="color1" value="0.6"/>
                <transform name="to_uv">
                    <scale x="60" y="60"/>
                </transform>
            </texture>
        </bsdf>
    </shape>
</scene>
