<?xml version="1.0" encoding="utf-8"?>
<!--
    A tutorial-style scene: 36 diffuse boxes (scenes/diffuse_blocks/blocks.xml, included; each
    box a scaled, turned scenes/meshes/box.ply referring to one of three diffuse BSDFs by id)
    on a diffuse ground that fills the view, so the camera sees no background and no surface
    reflects the sky: the environment only lights. The environment is Mitsuba's envmap on a
    Radiance .hdr panorama (scenes/diffuse_blocks/sky.hdr: a sky with a sun 1 degree across),
    scaled by $scale and turned $angle degrees about +Y, as Mitsuba's tutorial scenes do.
    All of it is made by scripts/make_scenes.py.
    Render:   mi-envmap render scenes/diffuse_blocks.xml -o blocks.exr
    Compare:  mi-envmap compare scenes/diffuse_blocks.xml, option out: a folder, with
              modes emitter (there is no shiny object for the reflectmap modes); the
              ground truth and every configuration keep the envmap's scale and to_world
    Parameters (-D NAME=VALUE, or load_file(path, NAME=VALUE)): spp, width, height,
      scale and angle (the environment's).
-->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="width" value="320"/>
    <default name="height" value="240"/>
    <default name="scale" value="0.5"/>
    <default name="angle" value="20"/>

    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="45"/>
        <transform name="to_world">
            <lookat origin="0, 5, 7" target="0, -0.5, 0" up="0, 1, 0"/>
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

    <bsdf type="diffuse" id="clay">
        <rgb name="reflectance" value="0.7, 0.35, 0.2"/>
    </bsdf>
    <bsdf type="diffuse" id="stone">
        <rgb name="reflectance" value="0.55, 0.55, 0.5"/>
    </bsdf>
    <bsdf type="diffuse" id="moss">
        <rgb name="reflectance" value="0.25, 0.5, 0.2"/>
    </bsdf>
    <bsdf type="diffuse" id="ground">
        <rgb name="reflectance" value="0.4, 0.38, 0.35"/>
    </bsdf>

    <include filename="diffuse_blocks/blocks.xml"/>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="60"/>
            <rotate x="1" angle="-90"/>
            <translate y="-1"/>
        </transform>
        <ref id="ground"/>
    </shape>

    <emitter type="envmap" id="sky">
        <string name="filename" value="diffuse_blocks/sky.hdr"/>
        <float name="scale" value="$scale"/>
        <transform name="to_world">
            <rotate y="1" angle="$angle"/>
        </transform>
    </emitter>
</scene>
