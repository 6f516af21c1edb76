<?xml version="1.0" encoding="utf-8"?>
<!--
    Per-vertex reflection mapping, as the fixed-function pipeline did it: two mirror
    spheres with the reflectmap BSDF and texgen per_vertex (reflection vectors made at
    the vertices, texture coordinates interpolated across each triangle in map space):
      left   coarse, 8 rings x 16 segments (scenes/meshes/sphere_8x16.ply): the
             triangles show, the map's seams and poles zig-zag across them
      right  fine, 64 rings x 128 segments (scenes/meshes/sphere_64x128.ply): close to
             the per-pixel result
    Both read the scene's own environment (a lat-long map baked from $source).
    Meshes: scripts/make_scenes.py.
    Render:   mi-envmap render scenes/tessellated_spheres.xml -o per_vertex.exr
    Against per-pixel texgen:
              mi-envmap render scenes/tessellated_spheres.xml -D texgen=per_pixel -o per_pixel.exr
    Not a scene for mi-envmap compare: its spheres are reflection mapped already (no
    conductor to switch), which is the point of it.
    Parameters (-D NAME=VALUE, or load_file(path, NAME=VALUE)):
      texgen  per_vertex or per_pixel;  filter  nearest, bilinear or mipmap
      source  the environment (builtin:test, builtin:sunsky[?...] or a map file);
      res     its rows (lat-long: res x 2 res);  spp, width, height
-->
<scene version="3.0.0">
    <default name="source" value="builtin:test"/>
    <default name="res" value="256"/>
    <default name="spp" value="16"/>
    <default name="width" value="384"/>
    <default name="height" value="192"/>
    <default name="texgen" value="per_vertex"/>
    <default name="filter" value="bilinear"/>

    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="30"/>
        <transform name="to_world">
            <lookat origin="0, 0.8, 9" target="0, 0, 0" up="0, 1, 0"/>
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

    <!-- Perfect mirrors, one reflectmap BSDF per sphere (texgen per_vertex reads the
         vertices of its own shape). Declared at the top level, after the defaults, so
         that their $ parameters resolve (mi_envmap's loader moves inline reflectmap
         BSDFs to the top of the scene, before the defaults); written differently
         (material none / specular_reflectance 1, the same mirror) so that Mitsuba's
         parser does not merge two identical BSDFs into one shared by both shapes. -->
    <bsdf type="reflectmap" id="coarse_mirror">
        <string name="texgen" value="$texgen"/>
        <string name="filter" value="$filter"/>
        <string name="material" value="none"/>
    </bsdf>
    <bsdf type="reflectmap" id="fine_mirror">
        <string name="texgen" value="$texgen"/>
        <string name="filter" value="$filter"/>
        <rgb name="specular_reflectance" value="1"/>
    </bsdf>

    <shape type="ply" id="coarse">
        <string name="filename" value="meshes/sphere_8x16.ply"/>
        <transform name="to_world">
            <translate x="-1.25"/>
        </transform>
        <ref id="coarse_mirror"/>
    </shape>

    <shape type="ply" id="fine">
        <string name="filename" value="meshes/sphere_64x128.ply"/>
        <transform name="to_world">
            <translate x="1.25"/>
        </transform>
        <ref id="fine_mirror"/>
    </shape>
</scene>
