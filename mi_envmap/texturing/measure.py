"""What a texture costs on a surface: texel density, seam jumps, wasted texels.

For each textured shape of a scene (:func:`textured_shapes`, one :data:`METHODS` entry
per way of texturing), :func:`analyze_shape` measures

* **texel density**: texels per unit surface area at ``samples`` points uniform over
  the area (exact at each point: for uv, W H |det to_uv| / |dp/du x dp/dv|; for the
  cube map, N² / J(face, uv) times dω/dA = |n · q̂| / |q|² seen from the centre, J the
  cube's dω/(du dv)); reported as max/min, p99/p1 and the least density over the
  uniform one (texels / area): how much of the budget the worst-served place gets;
* **seam discontinuity**: at points on the seams (mesh edges where the two sides
  have different uv; the sphere's meridian u = 0 and its poles; the 12 cube edges
  for the cube map, cast from the centre), the colour jump ``|T(p + ε a) - T(p - ε a)|``
  (linear RGB, Euclidean) across the seam (a: the tangent across it, ε = 1e-5 of the
  shape's size, far below a texel), with the texture's own filter, against the
  *neighbouring-texel jump*: the same with nearest lookups, i.e. the step between the
  two texels that meet there. A seamless texture has a ratio near 0; a seam that
  clamps each side to its own border texel has a ratio near 1. The same jump at
  random interior points (``interior_jump_mean``) is the control that shows ε is
  small enough; ``seam_breaks`` is the share of seam points whose jump exceeds
  :data:`SEAM_BREAK` of a neighbouring-texel step (a seam that is rarely broken shows
  there, where the mean hides it);
* **wasted texels**: stored texels that no surface point reads (atlas gutters and
  packing; for the cube map the texels whose directions from the centre miss the
  shape);
* **MIP-mapping**: the same seam and interior jumps with the texture read at a coarse
  mip level (:data:`MIP_LEVEL`, each texel the mean of 4^L stored ones, bilinear
  there): a seamless texture stays seamless (cube map, polycube map), an atlas's charts
  bleed into their gutters and neighbours there;
* **shared texels** (where a method fails): the share of the surface area whose
  texture coordinate another part of the surface, farther than
  :data:`~.surface.SHARE_DISTANCE` of the shape's size, reads too (a cube map on a
  torus: every ray from the centre meets the tube twice; an atlas with overlapping
  charts; a polycube map that folds). No texture content can give both places their
  own colour: the method fails on that shape.

A new way of texturing is one :class:`~.surface.Method` and one entry of
:data:`METHODS`.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from ..mitsuba.camera import pixel_angle
from .cubemap import CubeMapping
from .polycube import PolycubeMapping
from .shapes import Method, TexturedShape, arr, on_surface, sample_surface
from .uv import UVMapping

__all__ = ["METHODS", "method_of", "textured_shapes", "set_pixel_angle", "texel_density",
           "eval_texture", "seam_samples", "SEAM_EPS", "SEAM_BREAK", "MIP_LEVEL", "SHARED_FAILURE",
           "seam_jumps",
           "shared_area", "used_texels", "analyze_shape"]

#: The texturing methods, by :attr:`TexturedShape.kind`.
METHODS: dict[str, Method] = {m.kind: m for m in (UVMapping(), CubeMapping(), PolycubeMapping())}


def method_of(tx: TexturedShape) -> Method:
    """The method that textures ``tx``."""
    return METHODS[tx.kind]


def _method_for(node) -> Method | None:
    return next((m for m in METHODS.values() if m.matches(node)), None)


def textured_shapes(scene) -> list[TexturedShape]:
    """Every shape whose BSDF reads a texture of one of :data:`METHODS` (its first such
    texture, ``reflectance`` first), in scene order."""
    found = []
    for i, shape in enumerate(scene.shapes()):
        bsdf = shape.bsdf()
        if bsdf is None:
            continue
        p = mi.traverse(bsdf)
        nodes = []
        for key in sorted(p.keys(), key=lambda k: (not k.startswith("reflectance."), k)):
            node = p.properties[key][2]
            method = _method_for(node)
            if method is not None and all(node is not n for _, n, _ in nodes):
                nodes.append((key.rsplit(".", 1)[0], node, method))
        if nodes:
            prefix, node, method = nodes[0]
            found.append(method.textured_shape(shape.id() or f"shape{i}", shape, node, p, prefix, scene))
    return found


def set_pixel_angle(scene, sensor=None) -> float:
    """Give every texture of :data:`METHODS` in ``scene`` that has a ``pixel_angle`` (for
    its ``mipmap`` footprint) the camera's: :func:`mi_envmap.mitsuba.camera.pixel_angle` of a
    perspective sensor (the first one by default). Returns the angle (0 for other
    sensors, which change nothing)."""
    sensor = sensor or (scene.sensors()[0] if scene.sensors() else None)
    angle = pixel_angle(sensor) if sensor is not None else 0.0
    if angle == 0.0:
        return 0.0
    p = mi.traverse(scene)
    keys = [k for k in p.keys() if k.endswith(".pixel_angle") and _method_for(p.properties[k][2])]
    for key in keys:
        p[key] = angle
    if keys:
        p.update()
    return angle


def texel_density(tx: TexturedShape, si) -> np.ndarray:
    """Texels per unit surface area (world units) at surface interactions ``si``."""
    return method_of(tx).texel_density(tx, si)


def eval_texture(tx: TexturedShape, si, nearest: bool = False, level: int | None = None) -> np.ndarray:
    """Texture values (n, 3) at ``si``: with the texture's own filter, or nearest; at
    mip ``level`` (bilinear, or nearest) when given."""
    if level is not None:
        return method_of(tx).level_values(tx, si, level, nearest)
    if nearest:
        return method_of(tx).nearest(tx, si)
    return arr(mi.Color3f(tx.texture.eval(si)))


def seam_samples(tx: TexturedShape, per_edge: int = 4, along: int = 64):
    """Points on the texture's seams, their normals and the tangents across the seams:
    (p, n, a) (k, 3) numpy, or None where the seams are not known (see each method's
    ``seam_samples``: ``per_edge`` points per seam edge of a mesh, ``along`` points per
    seam curve)."""
    return method_of(tx).seam_samples(tx, per_edge, along)


def _jump(tx: TexturedShape, p, n, a, eps: float, level: int | None = None):
    """Jumps across (p, a) (n: the normals at p) with the texture's filter (at mip
    ``level``: bilinear there) and with nearest lookups; and a mask of the points where
    both sides were found on the surface."""
    si_plus, hit_plus = on_surface(tx, p + eps * a, n)
    si_minus, hit_minus = on_surface(tx, p - eps * a, n)
    ok = hit_plus & hit_minus
    def step(nearest: bool) -> np.ndarray:
        return np.linalg.norm(eval_texture(tx, si_plus, nearest, level)
                              - eval_texture(tx, si_minus, nearest, level), axis=1)

    filt, near = step(False), step(True)
    return filt[ok], near[ok], ok


#: Offset across seams, relative to the shape's size (bounding-box diagonal).
SEAM_EPS = 1e-5
#: The coarse mip level of the MIP-mapping figures (texels 2^L times the stored ones
#: across).
MIP_LEVEL = 2
#: A seam point *breaks* where its jump exceeds this share of the mean neighbouring-texel
#: jump at the seams (``seam_breaks``: the share of seam points that do).
SEAM_BREAK = 0.25
#: Share of the surface with shared texels above which a method fails on a shape.
SHARED_FAILURE = 0.01


def seam_jumps(tx: TexturedShape, eps: float | None = None, interior: int = 4096, seed: int = 1,
               level: int | None = None) -> dict:
    """Colour jumps across the seams and, as control, at random interior points.

    Parameters
    ----------
    level : int, optional
        Read the texture at this mip level (bilinear; nearest for the texel jump)
        instead of with its own filter.

    Returns
    -------
    dict
        ``seam`` (jumps with the texture's filter), ``seam_texel`` (nearest: the
        neighbouring-texel jump) at the seam points (None when the seams are not
        known), ``interior`` (filter) at ``interior`` random points with random
        tangents, and ``eps`` (world units).
    """
    eps = SEAM_EPS * tx.size if eps is None else eps
    out = {"eps": eps, "seam": None, "seam_texel": None}
    samples = seam_samples(tx)
    if samples is not None and len(samples[0]):
        p, n, a = samples
        out["seam"], out["seam_texel"], _ = _jump(tx, p, n, a, eps, level)
    _, p, n = sample_surface(tx, interior, seed)
    rng = np.random.default_rng(seed)
    a = np.cross(n, rng.normal(size=n.shape))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    out["interior"], _, _ = _jump(tx, p, n, a, eps, level)
    return out


def shared_area(tx: TexturedShape, si, p: np.ndarray) -> float | None:
    """Share of the surface whose texels another part of it reads too (module
    docstring), at surface points ``p`` (at ``si``) uniform over the area; None where
    the method cannot tell."""
    shared = method_of(tx).shared(tx, si, p)
    return None if shared is None else float(np.mean(shared))


def used_texels(tx: TexturedShape) -> np.ndarray:
    """Mask of the stored texels that some surface point reads (bitmap: (H, W); cube
    map: (F, N, N)); see each method's ``used_texels``."""
    return method_of(tx).used_texels(tx)


def _ratio(num: np.ndarray, den: np.ndarray) -> float:
    d = float(np.mean(den))
    return float(np.mean(num)) / d if d > 0 else float("nan")


def _seam_figures(jumps: dict, prefix: str = "") -> dict:
    """The seam figures of :func:`analyze_shape` (None where the seams are not known),
    their keys prefixed with ``prefix``."""
    if jumps is None or jumps["seam"] is None:
        out = {"seam_points": 0, "seam_jump_mean": None, "seam_jump_max": None,
               "seam_texel_jump_mean": None, "seam_jump_over_texel_jump": None,
               "seam_jump_max_over_texel_jump": None, "seam_breaks": None}
    else:
        s, t = jumps["seam"], jumps["seam_texel"]
        step = t > 1e-6
        out = {"seam_points": int(len(s)), "seam_jump_mean": float(s.mean()), "seam_jump_max": float(s.max()),
               "seam_texel_jump_mean": float(t.mean()), "seam_jump_over_texel_jump": _ratio(s, t),
               "seam_jump_max_over_texel_jump": float(np.max(s[step] / t[step])) if step.any() else 0.0,
               "seam_breaks": float(np.mean(s > SEAM_BREAK * t.mean()))}
    out["interior_jump_mean"] = None if jumps is None else float(np.mean(jumps["interior"]))
    return {prefix + k: v for k, v in out.items()}


def _failure(shared: float | None, extras: dict) -> str | None:
    """Why the method fails on the shape (one line), or None."""
    reasons = []
    if shared is not None and shared > SHARED_FAILURE:
        reasons.append(f"{100 * shared:.1f} % of the surface shares its texels with another part")
    if extras.get("fold_overs"):
        reasons.append(f"the polycube map folds at {extras['fold_overs']} triangles")
    return "; ".join(reasons) or None


def analyze_shape(tx: TexturedShape, samples: int = 1 << 16, seed: int = 0,
                  mip_level: int = MIP_LEVEL) -> dict:
    """Every figure of one textured shape (module docstring); plain numbers, plus
    ``used`` (the texel mask) under the key ``_used`` and the jumps under ``_jumps``
    (``_mip_jumps`` at ``mip_level``, None where the texture has no such level)."""
    si, p, _ = sample_surface(tx, samples, seed)
    density = texel_density(tx, si)
    area = float(dr.ravel(tx.shape.surface_area())[0])
    uniform = tx.texels / area
    finite = density[np.isfinite(density)]
    jumps = seam_jumps(tx)
    has_level = mip_level < method_of(tx).mip_levels(tx)
    mip_jumps = seam_jumps(tx, level=mip_level) if has_level else None
    used = used_texels(tx)
    shared = shared_area(tx, si, p)
    extras = method_of(tx).extras(tx)
    mip = _seam_figures(mip_jumps, "mip_")
    del mip["mip_seam_points"]
    return {
        "texels": tx.texels,
        "texels_used": int(used.sum()),
        "area": area,
        "texel_density_uniform": uniform,
        "texel_density_min": float(density.min()),
        "texel_density_max": float(density.max()),
        "texel_density_max_over_min": float(density.max() / density.min()),
        "texel_density_p99_over_p1": float(np.percentile(finite, 99) / np.percentile(finite, 1)),
        "min_density_over_uniform": float(density.min() / uniform),
        "wasted_texels": 1.0 - float(used.sum()) / tx.texels,
        **_seam_figures(jumps),
        "mip_level": mip_level if has_level else None,
        **mip,
        "shared_texel_area": shared,
        "failure": _failure(shared, extras),
        **extras,
        "_used": used, "_jumps": jumps, "_mip_jumps": mip_jumps,
    }
