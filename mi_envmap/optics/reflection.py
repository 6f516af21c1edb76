"""Reflection mapping as the lecture teaches it: the math behind the ``reflectmap`` BSDF.

A shiny object does not trace its reflection: it looks its environment map up with the
reflection vector r = 2 (n · v) n - v (v towards the viewer), scaled by the specular
reflectance. That is right for one point and a distant environment, and wrong
elsewhere: no occlusion, no inter-reflection, no parallax. Mitsuba has no way for a
BSDF to *emit* what it looks up, so the package pairs every ``reflectmap`` BSDF with
an attached surface emitter (``reflectmap_hook``, sampling weight 0) that returns
the looked-up radiance, while the BSDF itself scatters nothing. The scene
loaders add that emitter and hand each BSDF its camera
(:mod:`mi_envmap.mitsuba.reflectmap_scenes`).

Functions here are whole-array Dr.Jit code.
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi

from ..errors import InputError
from ..kernels import is_direction

#: texgen modes, the lecture's per-fragment and fixed-function per-vertex reflection vectors.
TEXGEN_MODES = ("per_pixel", "per_vertex")
#: GGX roughness (alpha) of the prefiltered levels that glossy lookups blend between.
PREFILTER_ALPHAS = (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.55, 0.7, 0.85, 1.0)


def reflect(v: mi.Vector3f, n: mi.Vector3f) -> mi.Vector3f:
    """Mirror direction of ``v`` (pointing away from the surface, towards the viewer) about ``n``."""
    return 2.0 * dr.dot(v, n) * n - v


# ------------------------------------------------------------------ footprints (ray cones)
def reflected_cone_angle(spread: mi.Float, distance: mi.Float, curvature: mi.Float) -> mi.Float:
    """Full angle of the reflected ray cone (Akenine-Moller et al. 2019, ray cones).

    A camera cone of full angle ``spread`` (rad) is ``distance * spread`` wide at the hit;
    across that width a surface of curvature ``curvature`` (1/length) turns its normal by
    ``width * curvature``, and reflection doubles the angle of the normal's turn.

    Returns
    -------
    mi.Float
        Full cone angle (rad), >= spread.
    """
    width = distance * spread
    return spread + 2.0 * width * dr.abs(curvature)


def cone_solid_angle(angle: mi.Float) -> mi.Float:
    """Solid angle (sr) of a cone of full angle ``angle`` (rad): 2π (1 - cos(angle / 2))."""
    half = dr.minimum(0.5 * angle, dr.pi)
    return 2.0 * dr.pi * (1.0 - dr.cos(half))


def triangle_curvature(mesh: "mi.Mesh", prim: mi.UInt32, active=True) -> mi.Float:
    """Curvature estimate (1/length) of mesh triangles from their vertex normals: the
    largest normal turn per unit length along the three edges."""
    idx = mesh.face_indices(prim, active)
    p = [mesh.vertex_position(idx[k], active) for k in range(3)]
    n = [mesh.vertex_normal(idx[k], active) for k in range(3)]
    curv = mi.Float(0.0)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        turn = dr.safe_acos(dr.clip(dr.dot(n[a], n[b]), -1.0, 1.0))
        curv = dr.maximum(curv, turn * dr.rcp(dr.maximum(dr.norm(p[a] - p[b]), 1e-12)))
    return curv


# ------------------------------------------------------------------ per-vertex texgen
def barycentrics(p: mi.Point3f, a: mi.Point3f, b: mi.Point3f, c: mi.Point3f) -> mi.Vector3f:
    """Barycentric coordinates of ``p`` (on the triangle's plane) in triangle (a, b, c)."""
    e1, e2, ep = b - a, c - a, p - a
    d11, d12, d22 = dr.dot(e1, e1), dr.dot(e1, e2), dr.dot(e2, e2)
    d1p, d2p = dr.dot(e1, ep), dr.dot(e2, ep)
    inv = dr.rcp(d11 * d22 - d12 * d12)
    v = (d22 * d1p - d12 * d2p) * inv
    w = (d11 * d2p - d12 * d1p) * inv
    return mi.Vector3f(1.0 - v - w, v, w)


def vertex_reflections(mesh, prim, eye: mi.Point3f, active=True):
    """Reflection vectors at the three vertices of each hit triangle, seen from ``eye``,
    with the vertex positions: ([r0, r1, r2], [p0, p1, p2])."""
    idx = mesh.face_indices(prim, active)
    positions, reflections = [], []
    for k in range(3):
        pk = mesh.vertex_position(idx[k], active)
        nk = dr.normalize(mesh.vertex_normal(idx[k], active))
        reflections.append(reflect(dr.normalize(eye - pk), nk))
        positions.append(pk)
    return reflections, positions


def per_vertex_lookup(env, frame, reflections, bary, filter="bilinear", active=True, wavelengths=None):
    """The fixed-function lookup: texture coordinates made at the vertices, interpolated
    linearly across the triangle in map space, then looked up (0 where not ``active``).

    ``frame`` maps world directions into the map frame (a JIT transform or None). A cube
    map's texture coordinates are the 3D vector (s, t, r) itself (GL_REFLECTION_MAP), so
    the interpolated vector picks its face per pixel (so for any map whose faces are
    ``perspective_faces``); every other parameterization interpolates its 2D (u, v) -
    with the first vertex's face for multi-face maps - so a triangle whose vertices
    straddle a seam or the sphere map's rim gets the wrong texels.

    A triangle that makes no texture coordinate - a zero vertex normal (its reflection
    vector is NaN) or zero area (NaN barycentrics) - looks up 0. With ``wavelengths``: the
    variant's spectrum there (see ``EnvMap.lookup_map``).
    """
    if frame is not None:
        reflections = [frame @ r for r in reflections]
    if env.param.perspective_faces:
        r = bary.x * reflections[0] + bary.y * reflections[1] + bary.z * reflections[2]
        return dr.select(active, env.lookup(dr.normalize(r), filter, wavelengths=wavelengths), 0.0)
    coords = [env.param.direction_to_map(r) for r in reflections]
    face = coords[0][0]
    uv = bary.x * coords[0][1] + bary.y * coords[1][1] + bary.z * coords[2][1]
    known = is_direction(reflections[0]) & is_direction(reflections[1]) & is_direction(reflections[2])
    return env.lookup_map(face, dr.clip(uv, 0.0, 1.0), filter, active=active & known, wavelengths=wavelengths)


# ------------------------------------------------------------------ glossy prefiltering
def prefilter_ggx(env, alpha: float, resolution: int | None = None, samples: int = 64):
    """The map convolved with a GGX lobe of roughness ``alpha`` around each direction,
    under the split-sum assumption n = v = r (Karis 2013), as cmgen and cmft do.

    Each texel averages ``samples`` GGX half-vector samples (a Hammersley set) weighted
    by n · l, and reads the source through its mip chain at the footprint of one sample
    (filtered importance sampling, Krivanek & Colbert 2008), which keeps the result
    free of sampling noise with few samples.

    Parameters
    ----------
    env : EnvMap
        Source map (its own parameterization is kept).
    alpha : float
        GGX roughness in (0, 1].
    resolution : int, optional
        Face edge of the result (default: the source's, halved for every doubling of
        alpha above 1/16, never below 8).

    Returns
    -------
    EnvMap
    """
    from ..maps.envmap import bake
    if not 0.0 < alpha <= 1.0:
        raise InputError(f"GGX roughness must lie in (0, 1], got {alpha}")
    if resolution is None:
        resolution = env.resolution
        a = alpha
        while a > 1.0 / 16.0 and resolution >= 16:
            resolution //= 2
            a /= 2.0
        resolution = max(8, resolution + (resolution % 2))
    env.mip_chain()
    env.upload(spectra_too=False)  # before the loop below: no upload inside a traced loop
    half_x, half_y, half_z, footprints = _ggx_samples(alpha, int(samples))

    def convolved(r):
        n = dr.normalize(r)
        frame = mi.Frame3f(n)
        width = dr.width(r)

        def body(k, acc, wsum):
            h = frame.to_world(mi.Vector3f(*(dr.gather(mi.Float, c, k) for c in (half_x, half_y, half_z))))
            l = 2.0 * dr.dot(n, h) * h - n
            value = env.eval(dr.normalize(l), "mipmap", dr.gather(mi.Float, footprints, k))
            w = dr.maximum(dr.dot(n, l), 0.0)
            return k + 1, acc + value * w, wsum + w

        state = (dr.zeros(mi.UInt32, width), dr.zeros(mi.Color3f, width), dr.zeros(mi.Float, width))
        _, acc, wsum = dr.while_loop(state, lambda k, acc, wsum: k < dr.width(footprints), body,
                                     labels=("k", "acc", "wsum"), label="prefilter_ggx")
        return acc * dr.rcp(dr.maximum(wsum, 1e-20))

    # one sample per texel: the convolution is the filter
    return bake(convolved, env.param, resolution, samples=1, to_world=env.to_world)


def _ggx_samples(alpha: float, count: int) -> tuple[mi.Float, mi.Float, mi.Float, mi.Float]:
    """The ``count`` GGX half-vector samples of roughness ``alpha`` around +Z (a Hammersley
    set), as arrays a kernel reads, so that one kernel serves every roughness: the half
    vectors' x, y, z and the solid angle (sr) each sample stands for, 1 / (count pdf(l))
    with pdf(l) = D(h) / 4 when n = v. Domain: alpha in (0, 1], count >= 1; range: unit
    half vectors with z > 0, footprints > 0."""
    a2 = alpha * alpha
    columns = [[], [], [], []]
    for k in range(count):
        u1 = (k + 0.5) / count
        cos2 = (1.0 - u1) / (1.0 + (a2 - 1.0) * u1)
        cos_h, sin_h = math.sqrt(cos2), math.sqrt(max(0.0, 1.0 - cos2))
        phi = 2.0 * math.pi * _radical_inverse(k)
        d = a2 / (math.pi * (cos2 * (a2 - 1.0) + 1.0) ** 2)
        for column, value in zip(columns, (sin_h * math.cos(phi), sin_h * math.sin(phi), cos_h, 4.0 / (count * d))):
            column.append(value)
    return tuple(mi.Float(column) for column in columns)


def _radical_inverse(k: int) -> float:
    """Van der Corput radical inverse in base 2."""
    result, f = 0.0, 0.5
    while k:
        result += f * (k & 1)
        k >>= 1
        f *= 0.5
    return result
