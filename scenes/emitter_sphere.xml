<?xml version="1.0" encoding="utf-8"?>
<!--
    A rough gold sphere over a diffuse floor, lit by a cube map baked at load time
    from Mitsuba's sunsky (zenith +Y, sun 30 degrees up). Load it with
    mi_envmap.load_file("scenes/emitter_sphere.xml") (or mi-envmap render), which
    registers the *_envmap plugins and sets the emitter's bounding sphere.
    Parameters (override as load_file(path, res=64, spp=16, ...)):
      res     face edge of the cube map (texels)
      spp     samples per pixel
      width, height   image size
      depth   path length limit
-->
<scene version="3.0.0">
    <default name="res" value="256"/>
    <default name="spp" value="64"/>
    <default name="width" value="256"/>
    <default name="height" value="256"/>
    <default name="depth" value="4"/>

    <integrator type="path">
        <integer name="max_depth" value="$depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 1.5, 5" target="0, 0.6, 0" up="0, 1, 0"/>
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

    <emitter type="cube_envmap">
        <string name="source" value="builtin:sunsky"/>
        <integer name="resolution" value="$res"/>
    </emitter>

    <shape type="sphere">
        <point name="center" x="0" y="1" z="0"/>
        <float name="radius" value="1"/>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <float name="alpha" value="0.2"/>
        </bsdf>
    </shape>

    <shape type="rectangle">
        <transform name="to_world">
            <scale value="10"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.5"/>
        </bsdf>
    </shape>
</scene>
