<!-- The scene of mi-envmap fit: three spheres on a floor that see the environment in
     three ways, so that a fit must recover it from sharp, blurred and integrated views:
       left    a perfect mirror (every direction it reflects, sharply)
       middle  a rough metal, roughconductor alpha 0.2 (a blurred image)
       right   a diffuse sphere (the irradiance only)
     over a diffuse floor, lit by a lat-long map of builtin:test.
     Render: mi-envmap render scenes/fit_spheres.xml -o spheres.exr
     Fit:    mi-envmap fit scenes/fit_spheres.xml, option out: a folder (the fit
             replaces the environment by each parameterization's map)
     Parameters (-D NAME=VALUE): source, res (its face edge), spp, width, height. -->
<scene version="3.0.0">
    <default name="source" value="builtin:test"/>
    <default name="res" value="64"/>
    <default name="spp" value="64"/>
    <default name="width" value="128"/>
    <default name="height" value="96"/>

    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 1.6, 6" target="0, 0.5, 0" up="0, 1, 0"/>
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

    <shape type="sphere" id="mirror">
        <point name="center" x="-1.25" y="0.5" z="0"/>
        <float name="radius" value="0.5"/>
        <bsdf type="conductor">
            <string name="material" value="none"/>
        </bsdf>
    </shape>

    <shape type="sphere" id="rough_metal">
        <point name="center" x="0" y="0.5" z="0"/>
        <float name="radius" value="0.5"/>
        <bsdf type="roughconductor">
            <string name="material" value="Al"/>
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.2"/>
        </bsdf>
    </shape>

    <shape type="sphere" id="diffuse">
        <point name="center" x="1.25" y="0.5" z="0"/>
        <float name="radius" value="0.5"/>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.7"/>
        </bsdf>
    </shape>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <scale value="3"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.4"/>
        </bsdf>
    </shape>
</scene>
