"""EnvMap: texels plus a parameterization, looked up over whole arrays of directions.

Storage: every mip level of every face is padded by the parameterization's border
(see ``Parameterization.pad``) and all of them live in one flat Dr.Jit array, so that
a lookup whose level differs per lane is still a handful of gathers. Lookups:

* ``nearest``: the texel whose centre is nearest in map space;
* ``bilinear``: seamless over cube edges, octahedral folds and the lat-long seam;
  no texel outside a disc (sphere, paraboloid) darkens it, since those hold the
  values of their valid neighbours (or, for the paraboloid, of the other face);
* ``mipmap``: trilinear over a chain built by solid-angle-weighted averaging, at the
  level where one texel covers the given footprint (a solid angle in sr).

Every texel index is in range by construction (:mod:`mi_envmap.kernels`): a vector that
names no direction (zero, NaN, infinite) looks up 0, and so does a NaN texture coordinate.
"""

from __future__ import annotations

import os
from typing import Callable, Union

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import param as params
from . import spectra
from .differentiable import mip_storage_matrix, with_derivative
from ..errors import InputError, SetupError, unknown_choice
from ..kernels import FILTERS, SOURCE_FILTERS, index_in_range, is_direction, mip_levels, opaque_uint32
from ..param.base import Parameterization, dilate_invalid
from ..param.latlong import LatLong
from .area_filter import refined
from .resample import PowerGrid, resample_map
from .sources import DISC_SAMPLED, ConcentratedSource, MapSource, is_builtin, parse_builtin, scalar_transform, source_function, sunsky_of_emitter



class EnvMap(MapSource):
    """An environment map: ``texels`` (faces, H, W, 3) float32 in ``param``'s layout.

    Parameters
    ----------
    param : str or Parameterization
        The parameterization (a registry name or instance).
    texels : numpy.ndarray
        Linear RGB radiance, shape ``param.shape(N)`` + (3,), finite and >= 0.
    to_world : mitsuba.ScalarTransform4f, optional
        Map frame to world frame (a rotation), as Mitsuba emitters take it.
    coefficients : numpy.ndarray, optional
        Spectral variants: the same texels as plugins store them, (faces, H, W, 4)
        coefficients and scale (:func:`mi_envmap.maps.spectra.stored`), which spectral
        lookups read; by default those of ``texels``.
    """

    def __init__(self, param: Union[str, Parameterization], texels: np.ndarray, to_world=None, coefficients=None):
        self.param = params.resolve(param)
        texels = np.ascontiguousarray(texels, dtype=np.float32)
        if texels.ndim != 4 or texels.shape[-1] != 3:
            raise InputError(f"{self.param.name}: texels must have shape (faces, H, W, 3), got {texels.shape}")
        n = self.param.resolution_of(texels.shape[:3])
        if n is None:
            raise InputError(f"{self.param.name}: texels of shape {texels.shape[:3]} do not fit; "
                             f"{self.param.name} needs {self.param.shape_text()}")
        try:
            self.param.check_resolution(n)
        except InputError as e:
            raise InputError(f"texels of shape {texels.shape[:3]}: {e}") from None
        self.texels = texels
        self.resolution = n
        self.to_world = scalar_transform(to_world)
        self._world_to_map = _jit_rotation(self.to_world.inverse())
        self._levels = [texels]  # the mip chain, once a mipmap lookup asked for it
        self._mip_built = False
        self._level_maps = {}  # level -> EnvMap, for bakes that read a coarser level
        self._data = None  # padded Dr.Jit storage, made on the first lookup
        self._tensor = None  # the exposed texels the storage's derivative follows (attach)
        self._stored = coefficients  # spectral variants: the texels' coefficients and scales (F, H, W, 4)
        self._coefficients = None  # spectral variants: their padded storage, made by upload()

    # ----------------------------------------------------------- properties
    @property
    def shape(self) -> tuple[int, int, int]:
        return self.texels.shape[:3]

    @property
    def texel_count(self) -> int:
        """Stored texels (the unused corners of disc layouts included)."""
        return int(np.prod(self.shape))

    def solid_angles(self) -> np.ndarray:
        """Exact texel solid angles, (faces, H, W) float64."""
        return self.param.grid_solid_angles(self.shape)

    def power(self) -> np.ndarray:
        """∫ L dω over the sphere per channel, from the texels (sum of texel x solid angle)."""
        return np.einsum("fhwc,fhw->c", self.texels.astype(np.float64), self.solid_angles())

    def mip_chain(self) -> list[np.ndarray]:
        """The texel arrays of every mip level, finest first (built on first use)."""
        if not self._mip_built:
            self._levels = build_mip_chain(self.param, self.texels)
            self._mip_built = True
            self._data = None
        return self._levels

    def level_map(self, level: int) -> "EnvMap":
        """The EnvMap of mip level ``level`` (0: this map), in this map's frame, made once."""
        if level == 0:
            return self
        if level not in self._level_maps:
            self._level_maps[level] = EnvMap(self.param, self.mip_chain()[level], to_world=self.to_world)
        return self._level_maps[level]

    # -------------------------------------------------------------- storage
    @property
    def coefficients(self) -> np.ndarray:
        """Spectral variants: the texels' upsampling coefficients and scales, (faces, H, W, 4)
        (:func:`mi_envmap.maps.spectra.stored`; made on first use unless given)."""
        if self._stored is None:
            self._stored = spectra.stored(self.texels)
        return self._stored

    def attach(self, tensor: "mi.TensorXf") -> None:
        """Make lookups differentiable in ``tensor``, the texels a plugin exposes (equal in
        value to ``texels``, (faces, H, W, 3), or in spectral variants to
        :attr:`coefficients`, (faces, H, W, 4), which spectral lookups read): gradients of
        the looked-up radiance flow through every filter, seam, pad texel and mip level
        into it (see :mod:`mi_envmap.maps.differentiable`). Nothing changes while it is not
        attached to the AD graph."""
        self._tensor = tensor
        self._data = None

    def _storage_matrix(self):
        levels = [level.shape[:3] for level in self._levels]
        return mip_storage_matrix(levels, self.param.pad, self.param.downsample)

    def upload(self, spectra_too: bool = True):
        """Pad every level and put them, one after the other, into one flat Dr.Jit array:
        done by the first lookup, or here beforehand, outside any traced call (plugins).
        In spectral variants, with ``spectra_too``, also the storage of :attr:`coefficients`,
        padded and mip-mapped the same way (Mitsuba's envmap makes the coefficients, so
        never inside a traced call; a spectral lookup needs them): linear in them, so that
        their derivative is exact and a write of the same coefficients renders the same;
        the pads that mix texels and the coarser levels therefore average coefficients and
        scales where RGB storage averages RGB. The attached tensor (:meth:`attach`) carries
        the derivative of this storage in spectral variants, of the RGB one otherwise."""
        levels = self._levels
        padded = [self.param.pad(level) for level in levels]
        self._level_shape = [lvl.shape[1:3] for lvl in levels]
        self._padded_shape = [p.shape[1:3] for p in padded]
        offsets = np.cumsum([0] + [p.size // 3 for p in padded])[:-1]
        self._level_offset = [int(o) for o in offsets]
        self._data = self._flat_storage(padded, not mi.is_spectral)
        self._coefficients = None
        if spectra_too and mi.is_spectral:
            chain = build_mip_chain(self.param, self.coefficients) if self._mip_built else [self.coefficients]
            self._coefficients = self._flat_storage([self.param.pad(level) for level in chain], True)
        # per-level tables, gathered by the per-lane level of mip-mapped lookups
        self._tab_offset = mi.UInt32(offsets.astype(np.uint32))
        self._tab_h = mi.UInt32(np.array([s[0] for s in self._level_shape], dtype=np.uint32))
        self._tab_w = mi.UInt32(np.array([s[1] for s in self._level_shape], dtype=np.uint32))
        # a level's sizes as opaque values, so that one kernel serves maps of every size
        self._dims = [opaque_uint32(h, w, hp, wp, offset) for (h, w), (hp, wp), offset
                      in zip(self._level_shape, self._padded_shape, self._level_offset)]
        (self._level_count,) = opaque_uint32(len(levels))

    def _flat_storage(self, padded: list, differentiable: bool) -> "mi.Float":
        """Padded levels one after the other as a flat Dr.Jit array, with the derivative of
        the attached tensor where ``differentiable``."""
        storage = mi.Float(np.concatenate([p.ravel() for p in padded]))
        if self._tensor is None or not differentiable:
            return storage
        key = (type(self.param), self.shape, len(self._levels))
        return with_derivative(storage, self._tensor, key, self._storage_matrix)

    def _level_dims(self, level):
        """(h, w, padded h, padded w, offset) of a level: ints, or per-lane arrays."""
        if isinstance(level, int):
            return self._dims[level]
        top, bottom, left, right = self.param.padding
        h = dr.gather(mi.UInt32, self._tab_h, level)
        w = dr.gather(mi.UInt32, self._tab_w, level)
        offset = dr.gather(mi.UInt32, self._tab_offset, level)
        return h, w, h + top + bottom, w + left + right, offset

    def taps(self, face, uv, filter: str = "bilinear", level=0) -> tuple[list, list]:
        """The stored texels a lookup at ``(face, uv)`` reads and their weights: flat indices
        into the padded storage of ``level`` (see :meth:`upload`; in range by construction,
        whatever ``face`` and ``uv``) and weights summing to 1; one tap for ``nearest``,
        four for ``bilinear``."""
        if self._data is None:
            self.upload(spectra_too=False)
        face = dr.minimum(face, self.shape[0] - 1)
        h, w, hp, wp, offset = self._level_dims(level)
        xy = self.param.padded_texel(uv, (h, w))
        if filter == "nearest":
            x = index_in_range(dr.round(xy.x), wp)
            y = index_in_range(dr.round(xy.y), hp)
            return [offset + (face * hp + y) * wp + x], [mi.Float(1.0)]
        x0 = dr.clip(dr.floor(xy.x), 0.0, mi.Float(wp - 2))
        y0 = dr.clip(dr.floor(xy.y), 0.0, mi.Float(hp - 2))
        fx, fy = xy.x - x0, xy.y - y0
        i00 = offset + (face * hp + index_in_range(y0, hp - 1)) * wp + index_in_range(x0, wp - 1)
        return ([i00, i00 + 1, i00 + wp, i00 + wp + 1],
                [(1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), (1.0 - fx) * fy, fx * fy])

    def _filtered(self, face, uv, filter, level=0, wavelengths=None):
        indices, weights = self.taps(face, uv, filter, level)
        if wavelengths is not None and mi.is_spectral:
            if self._coefficients is None:
                raise SetupError(f"{self.param.name}: a spectral lookup needs upload() first, outside traced code")
            return spectra.upsampled_spectrum(self._coefficients, indices, weights, wavelengths)
        value = dr.zeros(mi.Color3f, dr.width(uv))
        for i, wgt in zip(indices, weights):
            value += dr.gather(mi.Color3f, self._data, i) * wgt
        return value if wavelengths is None else spectra.from_rgb(value)

    # -------------------------------------------------------------- lookups
    def lookup(self, d: mi.Vector3f, filter: str = "bilinear", footprint=None, wavelengths=None) -> mi.Color3f:
        """Radiance in map-frame directions ``d`` (unit vectors).

        Parameters
        ----------
        d : mi.Vector3f
            Unit directions in the map frame. A vector that names no direction (zero, or
            with a NaN or infinite component, such as the normalised normal of a
            degenerate triangle) looks up 0.
        filter : {'nearest', 'bilinear', 'mipmap'}
        footprint : mi.Float, optional
            Solid angle (sr) that one lookup stands for; required by ``mipmap``.
        wavelengths : optional
            The rays' wavelengths: return the variant's spectrum (see :meth:`lookup_map`).

        Returns
        -------
        mi.Color3f or mi.UnpolarizedSpectrum
            Linear RGB radiance, >= 0 (0 where ``d`` is no direction); with ``wavelengths``
            the variant's spectrum.
        """
        face, uv = self.param.direction_to_map(d)
        return self.lookup_map(face, uv, filter, footprint, is_direction(d), wavelengths)

    def lookup_map(self, face, uv, filter="bilinear", footprint=None, active=True, wavelengths=None):
        """Like :meth:`lookup`, at texture coordinates ``(face, uv)``: face in 0 .. F - 1
        and uv in [0, 1]² (uv outside it reads the nearest edge). A face out of range, a
        NaN or infinite uv, or a lane not ``active`` looks up 0; every texel index is
        in range whatever the inputs. Linear RGB (mi.Color3f), or with ``wavelengths``
        (those of the rays) the active variant's spectrum as Mitsuba's envmap makes it
        (:mod:`mi_envmap.maps.spectra`; no white point)."""
        if filter == "mipmap":
            self.mip_chain()
        if self._data is None:
            self.upload(spectra_too=False)
        if filter not in FILTERS:
            raise InputError(unknown_choice("filter", filter, FILTERS))
        faces = self.shape[0]
        active = active & (face < faces) & dr.isfinite(uv.x) & dr.isfinite(uv.y)
        face = dr.minimum(face, faces - 1)
        value = (self._trilinear(face, uv, footprint, wavelengths) if filter == "mipmap"
                 else self._filtered(face, uv, filter, wavelengths=wavelengths))
        return dr.select(active, value, 0.0)

    def _trilinear(self, face, uv, footprint, wavelengths=None):
        """The mip-mapped lookup at the level where one texel covers ``footprint`` (sr)."""
        if footprint is None:
            raise InputError("the mipmap filter needs a footprint (solid angle per lookup)")
        h0, w0 = self._dims[0][:2]
        # level-0 texel solid angle at this point; one level up quadruples it
        texel_omega = dr.maximum(self.param.jacobian(face, uv), 1e-6) / mi.Float(h0 * w0)
        lod = 0.5 * dr.log2(dr.maximum(mi.Float(footprint), 1e-20) / texel_omega)
        lo, hi, t = mip_levels(lod, self._level_count)  # a NaN footprint reads level 0
        return dr.lerp(self._filtered(face, uv, "bilinear", lo, wavelengths),
                       self._filtered(face, uv, "bilinear", hi, wavelengths), t)

    def eval(self, d_world: mi.Vector3f, filter: str = "bilinear", footprint=None, wavelengths=None) -> mi.Color3f:
        """Radiance arriving from world-space directions ``d_world`` (see :meth:`lookup`)."""
        d = d_world if self._world_to_map is None else self._world_to_map @ d_world
        return self.lookup(d, filter, footprint, wavelengths)

    def radiance_function(self, filter: str = "bilinear") -> Callable[[mi.Vector3f], mi.Color3f]:
        """:meth:`eval` with ``filter`` (nearest or bilinear), as the source of a bake."""
        if filter not in SOURCE_FILTERS:
            raise InputError(f"unknown source filter {filter!r}; choose nearest or bilinear")
        return lambda d: self.eval(d, filter)

    def __repr__(self):
        return (f"EnvMap[{self.param.name}, resolution={self.resolution}, shape={self.shape}, "
                f"texels={self.texel_count}]")


def _jit_rotation(transform: "mi.ScalarTransform4f"):
    """The transform as an opaque JIT transform, or None for the identity (no work)."""
    if np.allclose(np.array(transform.matrix), np.eye(4), rtol=0.0, atol=0.0):
        return None
    t = mi.Transform4f(transform)
    dr.make_opaque(t)
    return t


# ------------------------------------------------------------------ mipmaps
def build_mip_chain(param: Parameterization, texels: np.ndarray) -> list[np.ndarray]:
    """Levels finest first, each the solid-angle-weighted average of the level below,
    down to a face edge of 1 (or the first odd edge)."""
    levels = [texels]
    n = texels.shape[1]
    while n % 2 == 0 and n > param.min_mip_resolution:
        levels.append(param.downsample(levels[-1]).astype(np.float32))
        n //= 2
    return levels


# ---------------------------------------------------------------- sources
def load_map_file(path, param: str | None = None, layout: str | None = None) -> EnvMap:
    """The EnvMap of a map file (see :func:`mi_envmap.io.read_map` for ``param`` and
    ``layout``); InputError naming the file if it is unreadable or its size is no map."""
    from .. import io
    mf = io.read_map(os.fspath(path), param=param, layout=layout)
    try:
        return EnvMap(mf.param, mf.texels)
    except InputError as e:  # e.g. a 1 x 1 image read as a sphere map
        raise InputError(f"{path}: a {mf.param} map of this size cannot be used: {e}") from None


def load_source(spec, param: str | None = None, layout: str | None = None):
    """A source specification -> an object :func:`bake` accepts.

    Parameters
    ----------
    spec : str or os.PathLike
        ``builtin:...`` (see :mod:`mi_envmap.maps.sources`) or the path of a map file (any
        parameterization and layout the files module reads).
    param, layout : str, optional
        Parameterization and layout of a file that does not record them (InputError
        with a built-in source).

    Returns
    -------
    EnvMap or ConcentratedSource
    """
    if is_builtin(spec):
        if param or layout:
            raise InputError(f"{spec}: a parameterization and a layout describe a map file, "
                             "not a built-in source")
        return parse_builtin(spec)
    return load_map_file(spec, param, layout)


# -------------------------------------------------------------------- bake
def bake(source, param: Union[str, Parameterization], resolution: int, samples: int = 4,
         to_world=None, filter: str = "bilinear", refine: bool = True) -> EnvMap:
    """Resample ``source`` into ``param`` at ``resolution``, area-filtered.

    * An EnvMap (a map file in any parameterization and layout; a Mitsuba ``envmap``
      emitter, :func:`map_of_envmap_emitter`) is resampled keeping every texel's power
      exactly (:func:`mi_envmap.maps.resample.resample_map`): each source texel's power is shared
      among the ``samples x samples`` strata per target texel that its filter's taps meet.
    * A function, a Mitsuba emitter or a ConcentratedSource's smooth part: each texel
      averages ``samples x samples`` stratified samples over its area (the centres of a
      regular grid of strata), weighted by the Jacobian and the valid-region mask; with
      ``samples`` = 1 a texel holds the source's value at its centre (0 off the valid
      region); with ``refine``, texels where it varies steeply are baked again with more strata
      (:mod:`mi_envmap.maps.area_filter`). A ConcentratedSource's cones (suns, far smaller than a texel) are integrated
      exactly instead: 64 x 64 stratified directions over each cone, each carrying its share
      of the cone's power into the texel it falls in (see :func:`splat_cones`). A Mitsuba ``sunsky`` emitter
      is such a source (:func:`mi_envmap.maps.sources.sunsky_of_emitter`); any other Mitsuba emitter
      but ``envmap`` is point-sampled as a function (``constant`` is then exact).

    Parameters
    ----------
    source : EnvMap, callable, mitsuba.Emitter or ConcentratedSource
        Radiance by world direction; a callable takes and returns Dr.Jit arrays
        (mi.Vector3f -> mi.Color3f); an emitter is evaluated as an environment.
    param : str or Parameterization
    resolution : int
        Face edge N (lat-long: N rows, 2N columns).
    samples : int
        Samples (strata) per target texel along each axis (>= 1).
    to_world : mitsuba.ScalarTransform4f, optional
        The new map's frame.
    filter : {'bilinear', 'nearest'}
        How an EnvMap source is looked up (the shape of the radiance inside its texels).
    refine : bool
        For a source that is not an EnvMap and ``samples`` > 1: bake again with more strata
        the texels where its radiance varies steeply (False: the plain ``samples x samples``
        point samples; ``samples`` = 1 is always each texel's centre value).

    Returns
    -------
    EnvMap
    """
    from ..limits import check_grid

    p = check_grid(param, resolution, samples)
    frame = scalar_transform(to_world)
    source = map_of_envmap_emitter(source) or sunsky_of_emitter(source) or source
    if isinstance(source, EnvMap):
        if filter not in SOURCE_FILTERS:
            raise InputError(f"unknown source filter {filter!r}; choose nearest or bilinear")
        to_target = _jit_rotation(frame.inverse() @ source.to_world)
        texels = resample_map(source, p, resolution, samples, to_target, filter).astype(np.float32)
        _check_baked(texels, source, p, resolution)
        return EnvMap(p, texels, to_world=frame)
    concentrated = isinstance(source, ConcentratedSource)
    radiance = source_function(source.smooth if concentrated else source, filter)
    faces, h, w = p.shape(resolution)
    value, weight = _area_filter(p, radiance, resolution, samples, _jit_rotation(frame))
    dr.eval(value, weight)  # one kernel for all outputs
    # channel by channel: converting the Color3f at once compiles a kernel for each size
    texels = np.stack([np.array(c, dtype=np.float64) for c in value], axis=-1)
    if refine and samples > 1:  # one sample: the value at the texel's centre, as asked
        texels = refined(p, radiance, resolution, samples, _jit_rotation(frame), texels)
    texels = texels.astype(np.float32).reshape(faces, h, w, 3)
    if p.invalid_region is not None:
        # a rim texel that holds a sliver of the disc but none of the samples takes its
        # neighbours' value rather than black; texels off the disc stay 0
        covered = np.array(weight > 0.0).reshape(faces, h, w)
        texels = dilate_invalid(texels, covered, iterations=1)
        texels[~p.texel_valid(resolution)] = 0.0
    if concentrated:
        texels = splat_cones(texels, p, source.cones, frame)
    _check_baked(texels, source, p, resolution)
    return EnvMap(p, texels, to_world=frame)


def _check_baked(texels: np.ndarray, source, p: Parameterization, resolution: int) -> None:
    """InputError blaming the source if a bake made NaN or infinite texels: finite texels
    near float32's largest value (3.4e38) overflow in the bake's weighted sums."""
    from ..io.validation import nonfinite_texels

    found = nonfinite_texels(texels)
    if found is None:
        return
    what = f"the bake to {p.name} at N = {resolution} made {found[0]} texel(s) infinite or NaN"
    peak = float(np.max(source.texels)) if isinstance(source, EnvMap) else None
    if peak is not None and np.isfinite(peak):
        raise InputError(f"{what}: its texels reach {peak:.3g}, too near float32's largest value "
                         f"({float(np.finfo(np.float32).max):.3g}) for the bake's weighted sums; scale the map down")
    raise InputError(f"{what}: its radiance is not finite there")


def bake_check(env: EnvMap, source, samples: int = 4, filter: str = "bilinear") -> dict:
    """How far the bake ``env`` (of ``source`` with ``samples`` strata per axis) lies from a
    converged bake of the same grid and frame, with :data:`~mi_envmap.maps.resample.REFERENCE_FACTOR`
    times the strata per axis (at most MAX_SAMPLES): :func:`mi_envmap.maps.resample.bake_error`'s
    figures and ``reference_samples``."""
    from ..limits import MAX_SAMPLES
    from .resample import REFERENCE_FACTOR, bake_error

    reference_samples = min(MAX_SAMPLES, samples * REFERENCE_FACTOR)
    reference = bake(source, env.param, env.resolution, samples=reference_samples, to_world=env.to_world,
                     filter=filter)
    return {**bake_error(env, reference), "reference_samples": reference_samples}


def map_of_envmap_emitter(emitter) -> EnvMap | None:
    """The lat-long EnvMap that a Mitsuba ``envmap`` emitter of an RGB variant holds (its
    texels times its ``scale``, its ``to_world``), so that a bake keeps its power; None for
    anything else."""
    if not isinstance(emitter, mi.Emitter) or emitter.class_name() != "EnvironmentMapEmitter":
        return None
    found = mi.traverse(emitter)
    data = np.array(found["data"], dtype=np.float32)  # (H, W + 2, C): one halo column each side
    if data.ndim != 3 or data.shape[-1] != 3:
        return None
    texels = data[None, :, 1:-1] * np.float32(dr.ravel(found["scale"])[0])
    return EnvMap(LatLong.name, texels, to_world=found["to_world"])


def _area_filter(p: Parameterization, radiance, resolution: int, samples: int, to_world_jit):
    """Per texel (in storage order): the Jacobian-weighted mean of ``radiance`` over the
    centres of ``samples x samples`` strata, and the summed Jacobian (0 where no
    stratum centre is valid). One stratum gives the value itself, unweighted."""
    faces, h, w = p.shape(resolution)
    ub, vb = p.texel_bounds((h, w))
    idx = dr.arange(mi.UInt32, faces * h * w)
    jit_w, jit_hw = opaque_uint32(w, h * w)  # one kernel for every grid size
    face = idx // jit_hw
    row = (idx - face * jit_hw) // jit_w
    col = idx - (idx // jit_w) * jit_w
    u0 = dr.gather(mi.Float, mi.Float(ub[:-1]), col)
    du = dr.gather(mi.Float, mi.Float(np.diff(ub)), col)
    v0 = dr.gather(mi.Float, mi.Float(vb[:-1]), row)
    dv = dr.gather(mi.Float, mi.Float(np.diff(vb)), row)
    inv_s = 1.0 / samples

    def stratum(a, v):
        uv = mi.Point2f(u0 + (a + 0.5) * inv_s * du, v)
        d = p.map_to_direction(face, uv)
        return radiance(d if to_world_jit is None else to_world_jit @ d), p.jacobian(face, uv)

    if samples == 1:
        value, weight = stratum(0, v0 + 0.5 * dv)
        return dr.select(weight > 0.0, value, 0.0), weight

    def row_of_strata(b, acc, weight):
        # one symbolic iteration per row of strata, the row itself unrolled: the
        # independent lookups of a row overlap their gathers
        v = v0 + (mi.Float(b) + 0.5) * inv_s * dv
        for a in range(samples):
            value, wgt = stratum(a, v)
            acc = acc + value * wgt
            weight = weight + wgt
        return b + 1, acc, weight

    _, acc, weight = dr.while_loop(
        state=(mi.UInt32(0), dr.zeros(mi.Color3f, dr.width(idx)), dr.zeros(mi.Float, dr.width(idx))),
        cond=lambda b, acc, weight: b < samples,
        body=row_of_strata)
    return dr.select(weight > 0.0, acc * dr.rcp(weight), 0.0), weight


def splat_cones(texels: np.ndarray, p: Parameterization, cones, frame, per_axis: int = 64) -> np.ndarray:
    """Add each cone's power to the texels it falls in, exactly to its own sampling:
    ``per_axis²`` stratified directions uniform over the cone (over a sun's disc, strictly
    inside it: :attr:`~mi_envmap.maps.sources.Cone.disc_half_angle`), each carrying
    L(d) Ω / count (Ω the cone's or the disc's exact solid angle) into the texel that holds it
    (a :class:`~mi_envmap.maps.resample.PowerGrid`: a rim sliver pools with its nearest receiving
    texel), divided by that texel's solid angle.
    """
    grid = PowerGrid(p, texels.shape[1])
    world_to_map = _jit_rotation(frame.inverse())
    a, b = np.meshgrid((np.arange(per_axis) + 0.5) / per_axis, (np.arange(per_axis) + 0.5) / per_axis)
    strata = mi.Point2f(a.ravel().astype(np.float32), b.ravel().astype(np.float32))
    for cone in cones:
        disc = cone.disc_half_angle
        local = mi.warp.square_to_uniform_cone(strata, float(np.cos(cone.half_angle if disc is None
                                                                    else DISC_SAMPLED * disc)))
        d = mi.Frame3f(mi.Vector3f(*cone.axis)).to_world(local)
        omega = 4.0 * np.pi * np.sin(0.5 * (cone.half_angle if disc is None else disc)) ** 2  # 2π(1 - cos)
        value = source_function(cone.radiance)(d)
        grid.add(d if world_to_map is None else world_to_map @ d, value * (omega / dr.width(d)))
    return (texels.astype(np.float64) + grid.radiance()).astype(np.float32)
