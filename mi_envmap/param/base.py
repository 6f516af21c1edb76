"""The interface every parameterization implements, and the texel-grid helpers they share.

A parameterization maps unit directions of its *map frame* to texture coordinates
``(face, u, v)`` and back. Conventions shared by all of them:

* ``u`` runs along image columns (left to right) and ``v`` along image rows (top
  to bottom), both in ``[0, 1]``; a face of ``height x width`` texels stores row 0
  first, as image files do.
* ``face`` is an integer in ``0 .. face_count - 1``.
* ``jacobian(face, uv)`` is the solid angle per unit ``(u, v)`` area, ``dω/(du dv)``,
  in steradians; it is 0 outside the valid region.
* Texel solid angles are exact integrals of that Jacobian over each texel (and its
  valid part), computed in float64 so that they sum to 4π to float64 precision.

Direction arrays are Dr.Jit arrays of the active Mitsuba variant (``mi.Vector3f``);
the functions are whole-array and branch-free, so they run in every JIT variant and,
one direction at a time, in ``scalar_rgb``.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from ..errors import InputError
from ..kernels import index_in_range
from .layouts import Layout, size_text

#: Largest face edge N anywhere in the package (the plugins, the command line, files).
MAX_RESOLUTION = 16384
#: Texel anisotropy (σ_max / σ_min of the map's Jacobian) above which a texel is too
#: stretched to count as an ordinary texel (see :attr:`Parameterization.singular_zone`).
STRETCHED_ANISOTROPY = 16.0
#: The facts that compare, the samplers, the lookups and the plugins read from a
#: parameterization: each has no default, so that every parameterization states it (its
#: class or the family class it derives from) and none inherits a value that hides it.
STATED_FACTS = ("invalid_region", "mitsuba_envmap", "perspective_faces", "follows_viewer",
                "singular_directions", "singular_zone", "conventions", "jacobian_rim_factor",
                "kink_lines", "folded", "min_mip_resolution", "padding")


def unstated_facts(cls: type) -> list[str]:
    """The names of :data:`STATED_FACTS` that ``cls`` (a Parameterization subclass) does
    not state, in that order: those no class of its MRO below Parameterization sets."""
    own = [vars(c) for c in cls.__mro__ if issubclass(c, Parameterization) and c is not Parameterization]
    return [f for f in STATED_FACTS if not any(f in d for d in own)]


class Parameterization:
    """Base class: one instance per parameterization, registered by name.

    Subclasses implement :meth:`direction_to_map`, :meth:`map_to_direction`,
    :meth:`jacobian`, :meth:`texel_solid_angles` and :meth:`pad`, and state their
    facts in the class attributes below (faces, layouts, limits on N, the valid
    region; each of :data:`STATED_FACTS` has no default); the methods have defaults
    that fit a grid whose texel ``(i, j)`` covers ``[i/W, (i+1)/W] x [j/H, (j+1)/H]``. Everything the package knows about one
    parameterization is read from its class: no other module names one.
    """

    #: Registry name, as used by the CLI, the XML plugins and file headers.
    name: str = ""
    #: Number of faces (1, 2 or 6).
    face_count: int = 1
    #: One line for ``--help`` and reports.
    description: str = ""
    #: Face labels, in face order (a ``faces`` file records its face's label).
    face_names: tuple[str, ...] = ("",)
    #: File-name suffixes of the faces in the ``faces`` layout: sets of one suffix per
    #: face, in face order; the first set is the one written, the others are read too.
    face_suffixes: tuple[tuple[str, ...], ...] = ()
    #: The file layouts; the first is the default for writing.
    layouts: tuple[Layout, ...] = ()
    #: The layouts that an image whose header names no parameterization is taken for
    #: when its size fits one of them (tried in registry order, then in this order).
    inferred_layouts: tuple[str, ...] = ()
    #: The shape of the valid region when some texels lie outside it: ``"disc"`` (the
    #: disc inscribed in each face, ``(2u - 1)² + (2v - 1)² <= 1``), or None when every
    #: texel holds part of the sphere.
    invalid_region: str | None
    #: Smallest face edge N.
    min_resolution: int = 2
    #: Why N must be even, for the message that refuses an odd one; None if it need not be.
    even_resolution: str | None = None
    #: Whether the map is exactly Mitsuba's own ``envmap`` (same u, v and texel centres),
    #: so that Mitsuba's warp samples it and the stock plugin reads its files.
    mitsuba_envmap: bool
    #: Whether each face is the central (perspective) projection of the sphere onto a
    #: plane: a 90-degree camera renders a face, and 3-D texture coordinates (s, t, r)
    #: interpolated over a triangle then projected (GL_REFLECTION_MAP) land on it exactly.
    perspective_faces: bool
    #: Whether the map is centred on the direction back to its viewer, as a photograph of
    #: a mirror ball: its frame may follow the camera (eye-space texture generation,
    #: GL_SPHERE_MAP).
    follows_viewer: bool
    #: Unit map-frame directions where the map is singular (its Jacobian's rank drops:
    #: the lat-long poles, the direction behind a mirror ball), shape (k, 3); empty if none.
    singular_directions: np.ndarray
    #: Angle (radians) about each of :attr:`singular_directions` within which the texels
    #: are stretched by more than :data:`STRETCHED_ANISOTROPY` (a report's seam zone
    #: reaches that far, whatever N); 0 for a map without singular directions. A test
    #: checks it against the texels' measured anisotropy.
    singular_zone: float
    #: Frames in which other renderers store this map, by name: the 4 x 4 matrix from this
    #: map frame to that renderer's frame, with which its files show right (the plugins'
    #: ``convention`` parameter puts it on the right of ``to_world``).
    conventions: dict[str, np.ndarray]

    # ------------------------------------------------------------ names
    @property
    def plugin_name(self) -> str:
        """The emitter plugin of this parameterization, ``<name>_envmap``."""
        return f"{self.name}_envmap"

    @property
    def plugin_class_name(self) -> str:
        """The Python class name of that emitter, e.g. ``CubeEnvMapEmitter``."""
        return f"{self.name.capitalize()}EnvMapEmitter"

    # ---------------------------------------------------------- layouts
    @property
    def default_layout(self) -> Layout:
        """The layout written unless another is asked for."""
        return self.layouts[0]

    @property
    def layout_names(self) -> tuple[str, ...]:
        """The canonical names of the layouts, the default first."""
        return tuple(lay.name for lay in self.layouts)

    def has_layout(self, name: str) -> bool:
        """Whether ``name`` (or an alias) is one of this parameterization's layouts."""
        return any(name in lay.names() for lay in self.layouts)

    def layout(self, name: str) -> Layout:
        """The layout called ``name`` (or one of its aliases); InputError if it is not one
        of this parameterization's."""
        key = str(name).strip().lower()
        for lay in self.layouts:
            if key in lay.names():
                return lay
        raise InputError(f"layout {name!r} is not a layout of {self.name}; "
                         f"{self.name} has: {', '.join(self.layout_names)}")

    def image_size_text(self, layout: Layout) -> str:
        """The size of one file of ``layout`` as 'width x height' in terms of N."""
        return size_text(layout.image_shape(self.face_shape(1)))

    def layout_resolution(self, layout: Layout, height: int, width: int) -> int | None:
        """The face edge N at which one file of ``layout`` is ``height x width`` in the
        canonical face shape ``face_shape(N)``, or None."""
        h1, w1 = layout.image_shape(self.face_shape(1))
        if height % h1 or width % w1 or height // h1 != width // w1 or height < h1:
            return None
        return height // h1

    def image_face_shape(self, layout: Layout, height: int, width: int) -> tuple[int, int] | None:
        """The face shape (H, W) of one file of ``layout`` that is ``height x width``
        when this parameterization reads it, or None (default: the canonical shape
        only, see :meth:`layout_resolution`)."""
        n = self.layout_resolution(layout, height, width)
        return None if n is None else self.face_shape(n)

    # ------------------------------------------------------------ files
    def file_attributes(self) -> dict[str, str]:
        """Header attributes that map files of this parameterization record beside its
        name: conventions that a later version may change (default: none)."""
        return {}

    def texels_from_file(self, texels: np.ndarray, header: dict, source: str) -> np.ndarray:
        """The texels ``(F, H, W, 3)`` of a file whose header is ours, in today's
        convention given what :meth:`file_attributes` the header records or lacks
        (default: as they are). ``source`` names the file in messages."""
        return texels

    # ------------------------------------------------------------------ sizes
    def face_shape(self, resolution: int) -> tuple[int, int]:
        """Shape ``(height, width)`` of one face for resolution N (the face edge)."""
        return (resolution, resolution)

    def shape(self, resolution: int) -> tuple[int, int, int]:
        """Shape ``(faces, height, width)`` of the texel array at resolution N."""
        return (self.face_count, *self.face_shape(resolution))

    def shape_text(self, channels: int = 3) -> str:
        """The texel array's shape in terms of N, e.g. ``(1, N, 2N, 3)`` (``channels``: its last axis)."""
        faces, h, w = self.shape(1)
        term = lambda k: "N" if k == 1 else f"{k}N"  # noqa: E731 - a two-line helper
        return f"({faces}, {term(h)}, {term(w)}, {channels})"

    def resolution_of(self, shape) -> int | None:
        """The face edge N of a texel array of shape ``(faces, H, W)``, or None when this
        parameterization does not take that grid (default: exactly ``shape(N)``, N = H;
        whether N is usable is :meth:`check_resolution`'s to say)."""
        shape = tuple(int(k) for k in shape)
        n = shape[1] if len(shape) == 3 else 0
        return n if n >= 1 and shape == self.shape(n) else None

    def texel_count(self, resolution: int) -> int:
        """Total stored texels at resolution N (unused corners of discs included)."""
        return int(np.prod(self.shape(resolution)))

    def resolution_for_texel_count(self, texels: int) -> int:
        """The resolution N whose stored texel count is nearest to ``texels`` (N >= 2, even)."""
        per_n2 = self.texel_count(2) / 4.0
        n = max(2, int(round(np.sqrt(texels / per_n2) / 2.0)) * 2)
        return n

    def check_resolution(self, resolution: int) -> None:
        """Raise :class:`~mi_envmap.errors.InputError` (a ValueError) unless N is a usable
        face edge for this parameterization: an integer in ``min_resolution ..
        MAX_RESOLUTION``, even where :attr:`even_resolution` says why it must be."""
        if isinstance(resolution, bool) or int(resolution) != resolution or resolution < self.min_resolution:
            raise InputError(f"{self.name}: resolution must be an integer >= {self.min_resolution}, "
                             f"got {resolution}")
        if resolution > MAX_RESOLUTION:
            raise InputError(f"{self.name}: resolution must be at most {MAX_RESOLUTION}, got {resolution}")
        if self.even_resolution and resolution % 2:
            raise InputError(f"{self.name}: resolution must be even ({self.even_resolution}), "
                             f"got {resolution}")

    def smallest_resolution(self) -> int:
        """The smallest face edge :meth:`check_resolution` accepts."""
        n = self.min_resolution
        return n + 1 if self.even_resolution and n % 2 else n

    # ------------------------------------------------------- continuous maps
    def direction_to_map(self, d: mi.Vector3f) -> tuple[mi.UInt32, mi.Point2f]:
        """Map unit directions (map frame) to ``(face, uv)``, uv in [0, 1]^2."""
        raise NotImplementedError

    def map_to_direction(self, face: mi.UInt32, uv: mi.Point2f) -> mi.Vector3f:
        """Map ``(face, uv)`` to unit directions; the exact inverse on the valid region."""
        raise NotImplementedError

    def jacobian(self, face: mi.UInt32, uv: mi.Point2f) -> mi.Float:
        """Solid angle per unit uv area, dω/(du dv) (sr); 0 outside the valid region."""
        raise NotImplementedError

    def jacobian_continued(self, face: mi.UInt32, uv: mi.Point2f) -> mi.Float:
        """The Jacobian's formula continued smoothly past the valid region (the disc
        layouts' rims), for densities that must stay smooth across a rim; equal to
        :meth:`jacobian` on the valid region (divided by 1 - r² for a map of
        :attr:`jacobian_rim_factor`), > 0."""
        return self.jacobian(face, uv)

    #: Whether the Jacobian vanishes on the disc's rim as 1 - r² does (r the disc radius,
    #: ``(2u - 1)² + (2v - 1)²``  = r²): :meth:`jacobian_continued` is then the smooth rest
    #: J / (1 - r²), continued past the rim, and samplers take the factor 1 - r² exactly
    #: (so that their density per steradian stays bounded next to the rim).
    jacobian_rim_factor: bool

    #: ``(u values, v values)`` of the lines inside a face along which the Jacobian
    #: has a kink (the sampler splits its cells there).
    kink_lines: tuple[tuple[float, ...], tuple[float, ...]]

    #: Whether the map folds the sphere over its square (the octahedral layouts: its border
    #: folds onto itself and its inner diamond's edges run diagonally through texels), so that
    #: a footprint mapped by the Jacobian on one side of a fold lands wrong on the other (the
    #: bake pushes only sources far finer than such a target: ``mi_envmap.maps.resample``).
    folded: bool

    def valid(self, face: mi.UInt32, uv: mi.Point2f) -> mi.Bool:
        """Mask of the texture coordinates that belong to the sphere's image."""
        return dr.full(mi.Bool, True, dr.width(uv))

    def singular_distance(self, d: mi.Vector3f) -> mi.Float:
        """Angular distance (rad) from unit map-frame directions to the nearest of
        :attr:`singular_directions`, in [0, π]; ``inf`` for a map without any."""
        nearest = dr.full(mi.Float, dr.inf, dr.width(d))
        for s in np.asarray(self.singular_directions, dtype=np.float64).reshape(-1, 3):
            s = mi.Vector3f(*(float(c) for c in s))
            nearest = dr.minimum(nearest, dr.atan2(dr.norm(dr.cross(d, s)), dr.dot(d, s)))  # exact near 0
        return nearest

    def seam_distance(self, d: mi.Vector3f) -> mi.Float:
        """Angular distance (rad) from unit map-frame directions to the nearest seam or
        singularity of the parameterization (where its lookups are most likely wrong)."""
        raise NotImplementedError

    # ------------------------------------------------------------ texel grid
    def uv_to_texel(self, uv: mi.Point2f, shape: tuple[int, int]) -> mi.Point2f:
        """Continuous texel coordinates of uv on an unpadded face of ``shape`` (H, W):
        texel ``(i, j)`` has its centre at ``(i, j)``."""
        return mi.Point2f(uv.x * shape[1] - 0.5, uv.y * shape[0] - 0.5)

    def texel_bounds(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Texel edges in u (W + 1 values) and v (H + 1 values), float64."""
        h, w = shape
        return np.linspace(0.0, 1.0, w + 1), np.linspace(0.0, 1.0, h + 1)

    def texel_index(self, u: np.ndarray, v: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """(row, column) of the texels that hold uv, numpy arrays in, int arrays out, always
        in range: uv outside [0, 1] gives the edge texel, NaN gives texel 0."""
        h, w = shape
        return texel_row_col(np.floor(v * h), np.floor(u * w), shape)

    def texel_at(self, face: mi.UInt32, uv: mi.Point2f, shape: tuple[int, int]) -> mi.UInt32:
        """Flat index ``(face * H + row) * W + col`` of the texel that holds uv, as
        :meth:`texel_index` picks it, on a grid of ``shape`` (H, W) per face: in range for
        any input (NaN included), since rows and columns are clamped in float before the cast."""
        h, w = shape
        return flat_texel_index(face, dr.floor(uv.y * h), dr.floor(uv.x * w), self.face_count, h, w)

    def onto_valid(self, face: mi.UInt32, uv: mi.Point2f) -> mi.Point2f:
        """uv where :meth:`valid`, else a nearby point of the valid region (default: uv)."""
        return uv

    def texel_valid_fraction(self, resolution: int) -> np.ndarray:
        """Share of each texel's area that lies in the valid region, (faces, H, W) float64
        in [0, 1] (default: 1 for the texels :meth:`texel_valid` holds)."""
        return self.texel_valid(resolution).astype(np.float64)

    def texel_centers_uv(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """uv of the texel centres as two (H, W) float64 arrays."""
        h, w = shape
        u = (np.arange(w) + 0.5) / w
        v = (np.arange(h) + 0.5) / h
        return np.meshgrid(u, v)

    def texel_solid_angles(self, resolution: int) -> np.ndarray:
        """Exact solid angle of every texel (its valid part), shape (faces, H, W), float64."""
        raise NotImplementedError

    def grid_solid_angles(self, shape) -> np.ndarray:
        """:meth:`texel_solid_angles` of a texel array of shape ``(faces, H, W)`` that
        :meth:`resolution_of` takes."""
        return self.texel_solid_angles(self.resolution_of(shape))

    def texel_valid(self, resolution: int) -> np.ndarray:
        """Texels that hold some part of the sphere (solid angle > 0), (faces, H, W) bool."""
        return np.ones(self.shape(resolution), dtype=bool)

    def texel_wholly_valid(self, resolution: int) -> np.ndarray:
        """Texels that lie wholly inside the valid region, shape (faces, H, W), bool."""
        return self.texel_valid(resolution)

    # --------------------------------------------------------------- mipmaps
    #: The coarsest face edge a mip chain goes down to.
    min_mip_resolution: int

    def downsample(self, texels: np.ndarray) -> np.ndarray:
        """One mip level up: each texel of the (F, H/2, W/2, C) result is the
        solid-angle-weighted mean of the 2 x 2 texels below it (H, W even)."""
        f, h, w, c = texels.shape
        omega = self.texel_solid_angles(h)
        weight = omega.reshape(f, h // 2, 2, w // 2, 2).sum(axis=(2, 4))
        total = (texels * omega[..., None]).reshape(f, h // 2, 2, w // 2, 2, c).sum(axis=(2, 4))
        return np.where(weight[..., None] > 0, total / np.maximum(weight, 1e-300)[..., None], 0.0)

    # --------------------------------------------------------------- padding
    #: Border texels added on each side of a face for seamless bilinear lookups:
    #: ``(top, bottom, left, right)``.
    padding: tuple[int, int, int, int]

    def padded_texel(self, uv: mi.Point2f, shape: tuple[int, int]) -> mi.Point2f:
        """Continuous texel coordinates of uv in the padded face storage."""
        xy = self.uv_to_texel(uv, shape)
        top, _, left, _ = self.padding
        return mi.Point2f(xy.x + left, xy.y + top)

    def pad(self, texels: np.ndarray) -> np.ndarray:
        """Add the border texels: ``(F, H, W, C) -> (F, H + top + bottom, W + left + right, C)``,
        filled so that bilinear lookups are continuous across every seam."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<Parameterization {self.name}>"


def texel_row_col(row: np.ndarray, col: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Float row and column indices -> int64 arrays in ``0 .. H - 1`` and ``0 .. W - 1``
    (NaN -> 0: numpy's cast of NaN is undefined)."""
    h, w = shape
    return (np.clip(np.nan_to_num(row, nan=0.0), 0, h - 1).astype(np.int64),
            np.clip(np.nan_to_num(col, nan=0.0), 0, w - 1).astype(np.int64))


def texel_points(p: Parameterization, resolution: int, samples: int) -> tuple[mi.UInt32, mi.Point2f]:
    """``(face, uv)`` of ``samples x samples`` stratum centres in every texel of ``p`` at
    face edge N, texel-major (texels in (face, row, col) order, strata row by row).

    Returns
    -------
    (mi.UInt32, mi.Point2f)
        Width ``p.texel_count(N) * samples²``; uv inside each texel's bounds.
    """
    faces, h, w = p.shape(resolution)
    ub, vb = p.texel_bounds((h, w))
    s = (np.arange(samples) + 0.5) / samples
    u = ub[:-1, None] + np.diff(ub)[:, None] * s[None, :]          # (W, s)
    v = vb[:-1, None] + np.diff(vb)[:, None] * s[None, :]          # (H, s)
    shape = (faces, h, w, samples, samples)                         # (F, H, W, s_v, s_u)
    uu = np.broadcast_to(u[None, None, :, None, :], shape)
    vv = np.broadcast_to(v[None, :, None, :, None], shape)
    ff = np.broadcast_to(np.arange(faces)[:, None, None, None, None], shape)
    return (mi.UInt32(ff.ravel().astype(np.uint32)),
            mi.Point2f(uu.ravel().astype(np.float32), vv.ravel().astype(np.float32)))


def flat_texel_index(face, row, col, faces: int, h: int, w: int) -> mi.UInt32:
    """``(face * h + row) * w + col`` from float row and column, each clamped into its range
    in float (a NaN to 0) before the cast, so that the index is in range by construction."""
    return (dr.minimum(mi.UInt32(face), faces - 1) * h + index_in_range(row, h)) * w + index_in_range(col, w)


def dilate_invalid(texels: np.ndarray, valid: np.ndarray, iterations: int = 2) -> np.ndarray:
    """Fill invalid texels from the mean of their valid 8-neighbours, ``iterations`` rings deep.

    ``texels`` is (F, H, W, C), ``valid`` (F, H, W). Texels farther than ``iterations``
    rings from the valid region keep their values. Returns a new array.
    """
    out = texels.astype(np.float64, copy=True)
    known = valid.copy()
    for _ in range(iterations):
        acc = np.zeros_like(out)
        cnt = np.zeros(known.shape, dtype=np.float64)
        padded = np.pad(out * known[..., None], ((0, 0), (1, 1), (1, 1), (0, 0)))
        kpad = np.pad(known.astype(np.float64), ((0, 0), (1, 1), (1, 1)))
        h, w = known.shape[1:]
        for dy in (0, 1, 2):
            for dx in (0, 1, 2):
                acc += padded[:, dy:dy + h, dx:dx + w]
                cnt += kpad[:, dy:dy + h, dx:dx + w]
        fill = (~known) & (cnt > 0)
        out[fill] = acc[fill] / cnt[fill][:, None]
        known = known | fill
    return out.astype(texels.dtype)


def select_chain(index, values):
    """``values[index]`` for a Dr.Jit integer array and a short list of Dr.Jit values."""
    result = values[-1]
    for k in range(len(values) - 2, -1, -1):
        result = dr.select(index == k, values[k], result)
    return result
