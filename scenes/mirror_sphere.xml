<!-- The lecture's mirror sphere: one perfect mirror in an environment, nothing else,
     so a reflection map is right everywhere but for its parameterization.
     mi-envmap render scenes/mirror_sphere.xml; the demo compares it under
     builtin:sunsky and builtin:test. $source, $res: the environment. -->
<scene version="3.0.0">
    <default name="source" value="builtin:test"/>
    <default name="res" value="256"/>
    <default name="spp" value="64"/>
    <default name="width" value="256"/>
    <default name="height" value="256"/>

    <integrator type="path">
        <integer name="max_depth" value="8"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="24"/>
        <transform name="to_world">
            <lookat origin="0, 0.6, 6" target="0, 0, 0" up="0, 1, 0"/>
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

    <shape type="sphere" id="ball">
        <bsdf type="conductor">
            <string name="material" value="none"/>
        </bsdf>
    </shape>
</scene>
