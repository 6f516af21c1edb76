"""Direction look-up tables: any function of direction tabulated in a parameterization.

A :class:`DirectionLUT` stores a function ``f(d) -> 3 values`` of unit directions in a
map of any of the package's parameterizations and returns it for any direction with
the same nearest / bilinear / mip-mapped lookups as the environment maps (seamless
over cube edges). Two examples:

* the lecture's **normalization cube map** (:func:`normalization_cubemap`): RGB =
  the normalised (s, t, r) of the lookup direction, the hardware trick that
  normalised a vector with one texture fetch. :func:`measure_normalization` gives
  its angular error and length error against exact normalisation: ``nearest``
  returns the stored unit vectors (length error 0 up to float32 rounding) with the
  angle to the nearest texel centre as error; ``bilinear`` returns blends of unit
  vectors, shorter than unit between texel centres, with a far smaller angular
  error (the reason to turn filtering off when the length matters);
* a BSDF's **directional albedo** (:func:`albedo_lut`), by Monte Carlo with
  ``BSDF.sample`` in the local frame, checked against direct evaluation by
  :func:`measure_albedo_lut`.

Storage (a choice, documented here): the texels of an :class:`~mi_envmap.maps.envmap.EnvMap`
are radiance, and the package's files clamp negative texels to 0. A table therefore
stores *encoded* values ``t = scale * v + bias`` that are >= 0, and decodes every
lookup with ``v = (t - bias) / scale``. Interpolation commutes with this affine map,
so decoding a filtered lookup is exact (up to float32 rounding). The encoding is
picked from the tabulated values (:func:`choose_encoding`): none for values >= 0,
``0.5 v + 0.5`` (the 8-bit normalization cube maps' own) for values in [-1, 1],
and a map of [min, max] onto [0, 1] otherwise. ``bits`` quantises the encoded values
to that many bits per channel, as fixed-point texture formats did.

Files (:meth:`DirectionLUT.save`, :meth:`DirectionLUT.load`): float32 EXR in the
parameterization's layout, with the usual header attributes plus
``mi_envmap_lut_encoding`` ("scale bias"), ``mi_envmap_lut_kind`` (vector or colour)
and ``mi_envmap_lut_bits``.

``mi-envmap lut`` prints the error tables (``--json`` for JSON).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence, Union

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import param as params
from ..maps.sampling import uniform_directions
from ..maps.envmap import EnvMap, bake
from ..errors import InputError, unknown_choice
from ..kernels import FILTERS, SOURCE_FILTERS
from ..limits import check_count
from ..param.base import Parameterization

__all__ = ["Encoding", "IDENTITY", "OFFSET", "choose_encoding", "DirectionLUT", "tabulate",
           "normalization_cubemap", "measure_normalization",
           "normalization_error_table", "albedo_function", "albedo_lut", "measure_albedo_lut",
           "albedo_error_table", "ALBEDO_BSDFS"]

#: EXR header attributes of a table file.
HEADER_ENCODING = "mi_envmap_lut_encoding"
HEADER_KIND = "mi_envmap_lut_kind"
HEADER_BITS = "mi_envmap_lut_bits"
#: What a table returns: Dr.Jit type by kind.
KINDS = ("vector", "colour")


@dataclass(frozen=True)
class Encoding:
    """Stored value ``t = scale * v + bias`` (>= 0); ``v = (t - bias) / scale``."""

    scale: float
    bias: float

    def encode(self, v):
        return v * self.scale + self.bias

    def decode(self, t):
        return (t - self.bias) * (1.0 / self.scale)

    def __str__(self):
        return f"{self.scale!r} {self.bias!r}"

    @classmethod
    def parse(cls, text: str) -> "Encoding":
        try:
            scale, bias = (float(x) for x in text.split())
        except ValueError:
            raise InputError(f"bad look-up table encoding {text!r}: expected 'scale bias'") from None
        if not (math.isfinite(scale) and math.isfinite(bias)) or scale <= 0:
            raise InputError(f"bad look-up table encoding {text!r}: scale must be > 0")
        return cls(scale, bias)


#: No encoding: the values are stored as they are (they must be >= 0).
IDENTITY = Encoding(1.0, 0.0)
#: [-1, 1] -> [0, 1], the encoding of 8-bit normalization cube maps.
OFFSET = Encoding(0.5, 0.5)


def choose_encoding(values: np.ndarray) -> Encoding:
    """The encoding for tabulated values: IDENTITY if all are >= 0, OFFSET if all lie
    in [-1, 1], else the map of [min, max] onto [0, 1]."""
    lo, hi = float(np.min(values)), float(np.max(values))
    if lo >= 0.0:
        return IDENTITY
    if lo >= -1.0 and hi <= 1.0:
        return OFFSET
    span = max(hi - lo, 1e-30)
    return Encoding(1.0 / span, -lo / span)


def _quantize(t: np.ndarray, bits: int) -> np.ndarray:
    levels = float(2 ** bits - 1)
    return (np.round(np.clip(t, 0.0, 1.0) * levels) / levels).astype(np.float32)


class DirectionLUT:
    """A function of direction, tabulated (see the module docstring).

    Parameters
    ----------
    env : EnvMap
        The encoded texels (>= 0) in their parameterization, and the map frame.
    encoding : Encoding
        How the texels encode the values.
    kind : {'vector', 'colour'}
        What lookups return: ``mi.Vector3f`` or ``mi.Color3f``.
    bits : int, optional
        Bits per channel the encoded texels were quantised to (None: float32).
    name : str
        A label for tables and reprs.
    """

    def __init__(self, env: EnvMap, encoding: Encoding = IDENTITY, kind: str = "vector",
                 bits: int | None = None, name: str = ""):
        if kind not in KINDS:
            raise InputError(unknown_choice("look-up table kind", kind, KINDS))
        if float(env.texels.min(initial=0.0)) < 0.0:
            raise InputError("look-up table texels must be >= 0 (encode signed values)")
        self.env = env
        self.encoding = encoding
        self.kind = kind
        self.bits = bits
        self.name = name

    # ----------------------------------------------------------- properties
    @property
    def param(self) -> Parameterization:
        return self.env.param

    @property
    def resolution(self) -> int:
        return self.env.resolution

    @property
    def texel_count(self) -> int:
        return self.env.texel_count

    def values(self) -> np.ndarray:
        """The tabulated values (decoded texels), (faces, H, W, 3) float64."""
        return self.encoding.decode(self.env.texels.astype(np.float64))

    # -------------------------------------------------------------- lookups
    def lookup(self, d: mi.Vector3f, filter: str = "bilinear", footprint=None):
        """The tabulated function at unit map-frame directions ``d``.

        Parameters
        ----------
        d : mi.Vector3f
            Unit directions (map frame).
        filter : {'nearest', 'bilinear', 'mipmap'}
        footprint : mi.Float, optional
            Solid angle (sr) per lookup, for ``mipmap``.

        Returns
        -------
        mi.Vector3f or mi.Color3f
            Decoded values (``kind``).
        """
        t = self.env.lookup(d, filter, footprint)
        v = (t - self.encoding.bias) * (1.0 / self.encoding.scale)
        return mi.Vector3f(v) if self.kind == "vector" else mi.Color3f(v)

    def eval(self, d_world: mi.Vector3f, filter: str = "bilinear", footprint=None):
        """:meth:`lookup` at world directions (through the map's ``to_world``)."""
        t = self.env.eval(d_world, filter, footprint)
        v = (t - self.encoding.bias) * (1.0 / self.encoding.scale)
        return mi.Vector3f(v) if self.kind == "vector" else mi.Color3f(v)

    # ---------------------------------------------------------------- files
    def save(self, path: Union[str, os.PathLike], layout: str | None = None) -> Path:
        """Write the encoded texels as float32 EXR with the encoding in the header."""
        from .. import io as mio
        path = Path(path)
        if path.suffix.lower() != ".exr":
            raise InputError(f"{path}: a look-up table is written as .exr (float32); PNG "
                             "would sRGB-encode and clip the stored values")
        p = self.param
        lay = p.layout(mio.canonical_layout(layout, p)) if layout else p.default_layout
        if lay.per_face_files:
            raise InputError(f"{path}: write a look-up table in a one-file layout, not {lay.name!r}")
        (image,) = lay.pack(self.env.texels)
        attributes = {mio.HEADER_PARAMETERIZATION: p.name, mio.HEADER_LAYOUT: lay.name,
                      HEADER_ENCODING: str(self.encoding), HEADER_KIND: self.kind,
                      HEADER_BITS: "float32" if self.bits is None else str(self.bits)}
        return mio.write_image(path, image, attributes)

    @classmethod
    def load(cls, path: Union[str, os.PathLike], name: str = "") -> "DirectionLUT":
        """Read a table written by :meth:`save` (a map file without the encoding
        attribute is read with no encoding)."""
        from .. import io as mio
        mf = mio.read_map(path)
        encoding = Encoding.parse(mf.header.get(HEADER_ENCODING, str(IDENTITY)))
        kind = mf.header.get(HEADER_KIND, "vector")
        bits = mf.header.get(HEADER_BITS, "float32")
        bits = None if bits == "float32" else int(bits)
        return cls(EnvMap(mf.param, mf.texels), encoding, kind, bits, name or Path(path).stem)

    def __repr__(self):
        return (f"DirectionLUT[{self.name or 'unnamed'}: {self.param.name}, N={self.resolution}, "
                f"{self.kind}, encoding={self.encoding}, "
                f"{'float32' if self.bits is None else f'{self.bits} bits'}]")


# --------------------------------------------------------------- tabulation
def tabulate(fn: Callable[[mi.Vector3f], object], param: Union[str, Parameterization] = params.DEFAULT,
             resolution: int = 32, samples: int = 1, to_world=None,
             encoding: Union[str, Encoding] = "auto", bits: int | None = None,
             name: str = "") -> DirectionLUT:
    """Tabulate a Dr.Jit function of direction, with :func:`~mi_envmap.maps.envmap.bake`'s
    stratified area filter.

    Parameters
    ----------
    fn : callable
        ``fn(d) -> mi.Vector3f | mi.Color3f | any 3-vector`` for unit world directions
        ``d`` (mi.Vector3f), whole-array: it is called on one direction per texel (per
        stratum of the texel when ``samples`` > 1), lane ``k`` in texel ``k``, texels in
        storage order (so it may do its own Monte Carlo over those lanes).
    param : str or Parameterization
        Where to store it (default :data:`mi_envmap.param.DEFAULT`).
    resolution : int
        Face edge N.
    samples : int
        1: each texel holds ``fn`` at its centre (right for a normalization map: the
        texel centres then hold exact unit vectors). S > 1: the solid-angle-weighted
        mean of ``fn`` over S x S stratum centres of the texel (an area filter).
    to_world : mitsuba.ScalarTransform4f, optional
        Map frame to world frame (a rotation).
    encoding : 'auto', 'offset', 'none' or Encoding
        See :func:`choose_encoding` ('auto': from the values of the texels that hold
        part of the sphere); 'offset' is OFFSET, 'none' IDENTITY.
    bits : int, optional
        Quantise the encoded texels to this many bits (1..16); they must lie in [0, 1].
    name : str
        Label.

    Returns
    -------
    DirectionLUT
        ``kind`` 'colour' when ``fn`` returns mi.Color3f, else 'vector'.
    """
    label = name or "tabulate"
    if bits is not None and (int(bits) != bits or not 1 <= bits <= 16):
        raise InputError(f"bits must be an integer in 1 .. 16, got {bits}")
    chosen = _encoding(encoding)
    colour = []  # whether fn returns colours, seen when bake traces it

    def as_colour(d):
        value = fn(d)
        colour.append(isinstance(value, mi.Color3f))
        return mi.Color3f(value)

    env = bake(as_colour, param, resolution, samples=samples, to_world=to_world)
    texels = env.texels.astype(np.float64)
    if not np.all(np.isfinite(texels)):
        raise InputError(f"{label}: the function returned NaN or infinite values")
    chosen = chosen or choose_encoding(texels[env.param.texel_valid(resolution)])
    stored = chosen.encode(texels)
    if stored.min() < -1e-6:
        raise InputError(f"{label}: encoding {chosen} leaves values below 0 "
                         f"(min {stored.min():.4g}); use encoding='auto'")
    stored = np.maximum(stored, 0.0).astype(np.float32)
    if bits is not None:
        if stored.max() > 1.0 + 1e-6:
            raise InputError(f"{label}: {bits}-bit storage needs encoded values in "
                             f"[0, 1], got up to {stored.max():.4g}")
        stored = _quantize(stored, bits)
    kind = "colour" if colour[0] else "vector"
    return DirectionLUT(EnvMap(env.param, stored, to_world=env.to_world), chosen, kind, bits, name)


def _encoding(encoding: Union[str, Encoding]) -> Encoding | None:
    """The Encoding a :func:`tabulate` argument names (None: 'auto', chosen from the values)."""
    if isinstance(encoding, Encoding):
        return encoding
    choices = {"auto": None, "offset": OFFSET, "none": IDENTITY}
    if encoding not in choices:
        raise InputError(unknown_choice("encoding", encoding, choices))
    return choices[encoding]


def normalization_cubemap(resolution: int, param: Union[str, Parameterization] = params.DEFAULT,
                          bits: int | None = None) -> DirectionLUT:
    """The normalization cube map: each texel holds the unit vector of its centre's
    direction (RGB = normalised (s, t, r), stored as 0.5 v + 0.5)."""
    return tabulate(lambda d: dr.normalize(d), param, resolution, samples=1, encoding="offset",
                    bits=bits, name=f"normalization N={resolution}")


# -------------------------------------------------------------- measurement
def _footprint_for(lut: DirectionLUT, d: mi.Vector3f, texels: float) -> mi.Float:
    """The solid angle of ``texels x texels`` level-0 texels at ``d`` (lod = log2 texels)."""
    face, uv = lut.param.direction_to_map(d)
    h, w = lut.param.face_shape(lut.resolution)
    return lut.param.jacobian(face, uv) * (texels * texels / (h * w))


def measure_normalization(lut: DirectionLUT, filter: str = "bilinear", count: int = 1 << 18,
                          seed: int = 0, mip_texels: float = 2.0) -> dict:
    """Angular and length error of a normalization map against exact normalisation.

    Parameters
    ----------
    lut : DirectionLUT
        A table of unit vectors (e.g. :func:`normalization_cubemap`).
    filter : {'nearest', 'bilinear', 'mipmap'}
    count : int
        Directions, uniform on the sphere (:func:`~mi_envmap.maps.sampling.uniform_directions`).
    mip_texels : float
        For ``mipmap``: the footprint is ``mip_texels``² level-0 texels (lod =
        log2(mip_texels), 1 by default).

    Returns
    -------
    dict
        ``angle_mean_deg``, ``angle_rms_deg``, ``angle_p99_deg``, ``angle_max_deg``
        (angle between the returned vector and the direction, degrees);
        ``length_error_mean`` (mean of 1 - |v|), ``length_error_max`` (max of
        | |v| - 1 |), ``length_min``, ``length_max``; and the settings.
    """
    if filter not in FILTERS:
        raise InputError(unknown_choice("filter", filter, FILTERS))
    check_count(count, "--count")
    dirs = uniform_directions(count, seed).astype(np.float32)
    d = mi.Vector3f(dirs.T)
    fp = _footprint_for(lut, d, mip_texels) if filter == "mipmap" else None
    v = np.array(lut.lookup(d, filter, fp), dtype=np.float64).T
    exact = dirs.astype(np.float64)
    exact /= np.linalg.norm(exact, axis=1, keepdims=True)
    length = np.linalg.norm(v, axis=1)
    angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(v, exact), axis=1),
                                  np.einsum("ij,ij->i", v, exact)))
    return {
        "param": lut.param.name, "resolution": lut.resolution, "filter": filter,
        "bits": "float32" if lut.bits is None else lut.bits, "directions": count,
        **({"mip_lod": float(np.log2(mip_texels))} if filter == "mipmap" else {}),
        "angle_mean_deg": float(angle.mean()),
        "angle_rms_deg": float(np.sqrt(np.mean(angle ** 2))),
        "angle_p99_deg": float(np.percentile(angle, 99)),
        "angle_max_deg": float(angle.max()),
        "length_error_mean": float(np.mean(1.0 - length)),
        "length_error_max": float(np.max(np.abs(length - 1.0))),
        "length_min": float(length.min()),
        "length_max": float(length.max()),
    }


def normalization_error_table(resolutions: Sequence[int] = (8, 16, 32, 64, 128, 256),
                              filters: Sequence[str] = FILTERS, count: int = 1 << 18,
                              bits: int | None = None, param: str = params.DEFAULT,
                              mip_texels: float = 2.0) -> list[dict]:
    """:func:`measure_normalization` for every resolution and filter (same directions)."""
    check_count(count, "--count")  # before any table is made
    rows = []
    for n in resolutions:
        lut = normalization_cubemap(n, param, bits)
        for f in filters:
            rows.append(measure_normalization(lut, f, count, mip_texels=mip_texels))
    return rows


# ------------------------------------------------------------ BSDF albedo
#: The BSDFs of the albedo example (Mitsuba plugin dictionaries), by label.
ALBEDO_BSDFS = {
    "roughconductor Au, GGX alpha_u 0.05, alpha_v 0.5": {
        "type": "roughconductor", "material": "Au", "distribution": "ggx",
        "alpha_u": 0.05, "alpha_v": 0.5},
    "roughplastic, GGX alpha 0.3": {
        "type": "roughplastic", "distribution": "ggx", "alpha": 0.3,
        "diffuse_reflectance": {"type": "rgb", "value": [0.5, 0.3, 0.1]}},
}


def albedo_function(bsdf: "mi.BSDF", spp: int = 1024, seed: int = 0) -> Callable:
    """``fn(d) -> mi.Color3f``: the directional albedo of ``bsdf``, ∫ f cos dω_o, for
    incident directions ``d`` of the local frame (z = normal), by ``spp`` samples of
    ``bsdf.sample`` per direction (weights f cos / pdf averaged).

    The function of the whole sphere is the albedo of (x, y, |z|): mirrored below
    the horizon, so that a table of it has no step at z = 0 (look it up for z > 0).
    Random numbers: Tiny Encryption Algorithm of (lane, sample, seed), so a call is
    reproducible and two seeds are independent.
    """
    if int(spp) != spp or spp < 1:
        raise InputError(f"spp must be an integer >= 1, got {spp}")

    def albedo(d: mi.Vector3f) -> mi.Color3f:
        n = dr.width(d)
        si = dr.zeros(mi.SurfaceInteraction3f, n)
        si.wi = dr.normalize(mi.Vector3f(d.x, d.y, dr.abs(d.z)))
        si.sh_frame = mi.Frame3f(mi.Normal3f(0.0, 0.0, 1.0))
        si.n = mi.Normal3f(0.0, 0.0, 1.0)
        lane = dr.arange(mi.UInt32, n)
        ctx = mi.BSDFContext()
        key = mi.UInt32(seed * 3 + 1)

        def body(i, acc):
            k = (i * 3) ^ (key << 20)
            u1 = mi.sample_tea_float32(lane, k)
            u2 = mi.Point2f(mi.sample_tea_float32(lane, k + 1), mi.sample_tea_float32(lane, k + 2))
            _, weight = bsdf.sample(ctx, si, u1, u2)
            w = mi.Color3f(weight)
            return i + 1, acc + dr.select(dr.isfinite(w.x) & dr.isfinite(w.y) & dr.isfinite(w.z), w, 0.0)

        _, acc = dr.while_loop(state=(mi.UInt32(0), dr.zeros(mi.Color3f, n)),
                               cond=lambda i, acc: i < spp, body=body)
        return acc * (1.0 / spp)

    return albedo


def albedo_lut(bsdf: Union["mi.BSDF", dict], param: Union[str, Parameterization] = params.DEFAULT,
               resolution: int = 16, spp: int = 1024, seed: int = 0,
               name: str = "albedo") -> DirectionLUT:
    """A table of a BSDF's directional albedo over local-frame directions
    (:func:`albedo_function` at each texel centre; a dict is loaded with mi.load_dict)."""
    if isinstance(bsdf, dict):
        bsdf = mi.load_dict(bsdf)
    return tabulate(albedo_function(bsdf, spp, seed), param, resolution, samples=1,
                    encoding="none", name=name)


def measure_albedo_lut(lut: DirectionLUT, bsdf: Union["mi.BSDF", dict], count: int = 256,
                       spp: int = 16384, seed: int = 12345, filter: str = "bilinear",
                       min_cos: float = 0.05) -> dict:
    """The table against direct evaluation (:func:`albedo_function` with ``spp``
    samples, another seed) at ``count`` random directions of the upper hemisphere
    with cos θ >= ``min_cos``.

    Returns
    -------
    dict
        ``abs_error_mean``, ``abs_error_max`` (over directions and channels), the
        direct estimate's own standard error (``direct_std_error``), the albedo's
        range over those directions, and the settings.
    """
    if isinstance(bsdf, dict):
        bsdf = mi.load_dict(bsdf)
    dirs = uniform_directions(4 * count, seed)
    dirs[:, 2] = np.abs(dirs[:, 2])
    dirs = dirs[dirs[:, 2] >= min_cos][:count].astype(np.float32)
    d = mi.Vector3f(dirs.T)
    direct = albedo_function(bsdf, spp, seed)(d)
    # its standard error, from a second independent estimate of the same size
    second = albedo_function(bsdf, spp, seed + 1)(d)
    table = lut.lookup(d, filter)
    a = np.array(direct, dtype=np.float64).T
    b = np.array(second, dtype=np.float64).T
    t = np.array(table, dtype=np.float64).T
    err = np.abs(t - a)
    return {
        "param": lut.param.name, "resolution": lut.resolution, "filter": filter,
        "directions": len(dirs), "direct_spp": spp,
        "abs_error_mean": float(err.mean()), "abs_error_max": float(err.max()),
        "direct_std_error": float(np.sqrt(np.mean((a - b) ** 2) / 2.0)),
        "albedo_min": float(a.min()), "albedo_max": float(a.max()),
    }


def albedo_error_table(resolutions: Sequence[int] = (4, 8, 16, 32), spp: int = 1024,
                       count: int = 256, direct_spp: int = 16384,
                       bsdfs: dict | None = None) -> list[dict]:
    """:func:`measure_albedo_lut` (bilinear and nearest) for each BSDF of
    :data:`ALBEDO_BSDFS` and resolution."""
    rows = []
    for label, spec in (bsdfs or ALBEDO_BSDFS).items():
        bsdf = mi.load_dict(spec)
        for n in resolutions:
            lut = albedo_lut(bsdf, params.DEFAULT, n, spp)
            for f in SOURCE_FILTERS:
                rows.append({"bsdf": label, "table_spp": spp,
                             **measure_albedo_lut(lut, bsdf, count, direct_spp, filter=f)})
    return rows
