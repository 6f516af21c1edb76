"""How much work one command or plugin may ask for: every size is checked here, before
any of the work is done, and refused with one line (InputError) when it is out of range
or cannot fit this machine's memory.

Sizes:

* a face edge N lies in ``min_resolution .. MAX_RESOLUTION`` (16384) of its
  parameterization (``Parameterization.check_resolution``, which the plugins share);
* area samples per texel axis lie in ``1 .. MAX_SAMPLES`` (64), as the emitter plugins'
  ``samples``: a bake unrolls one lookup per sample of a row, so the kernel grows with it;
* a render traces at most ``MAX_RAYS`` rays (pixels x samples per pixel): Dr.Jit indexes
  an array with 32 bits, and on a CPU more rays than that are hours of work;
* a seed lies in ``0 .. MAX_SEED`` (Mitsuba's samplers take a 32-bit seed);
* a scene file nests its elements at most ``MAX_XML_DEPTH`` deep: Mitsuba's parser
  recurses once per level and crashed the process (a segmentation fault) on 20,000
  nested BSDFs, long before any render.

Memory: each kind of work needs about so many bytes per texel, ray, pixel or point.
The figures are the growth of the peak resident memory over the size of the work,
measured on llvm_ad_rgb (``resource.getrusage`` around one call, N = 512 and 1024):
bake 127-144 bytes per texel, an emitter plugin 124-134, the texel analysis 219-233, a
capture 88, compare-texturing's surface measures 412-523 per surface point; a render
about 56 per pixel and under 1 per ray (its megakernel keeps a ray's state in registers:
1024 x 1024 pixels at 64 samples grew it by 59 MiB); decoding an image 12 per pixel.
They are rounded up below. Work that needs more than the memory available now
(``MemAvailable`` of /proc/meminfo, else ``os.sysconf``) is refused before it starts.
"""

from __future__ import annotations

import os

from .errors import InputError
from .param.base import MAX_RESOLUTION

__all__ = ["MAX_RESOLUTION", "MAX_SAMPLES", "MAX_RAYS", "MAX_SEED", "MAX_XML_DEPTH", "BYTES_PER_TEXEL", "BYTES_PER_IMAGE_PIXEL",
           "BYTES_PER_SURFACE_POINT", "available_memory", "check_memory", "check_grid",
           "check_samples", "check_render", "check_seed", "check_count", "check_texel_budget"]

#: Largest number of area samples per texel axis (S x S per texel).
MAX_SAMPLES = 64
#: Largest number of rays of one render (Dr.Jit's 32-bit array indices).
MAX_RAYS = 2**32 - 1
#: Largest seed of a render (Mitsuba's samplers take an unsigned 32-bit seed).
MAX_SEED = 2**32 - 1
#: Deepest nesting of elements in a scene file (real scenes nest fewer than 10 deep).
MAX_XML_DEPTH = 64
#: Bytes of memory per texel, by kind of work (measured, rounded up; module docstring).
BYTES_PER_TEXEL = {"bake": 160, "analysis": 256, "capture": 112}
#: Bytes of memory per ray of a render, and per pixel of its image (film, copies).
BYTES_PER_RAY = 2
BYTES_PER_PIXEL = 64
#: Bytes per pixel of a decoded image (float32 RGB).
BYTES_PER_IMAGE_PIXEL = 12
#: Bytes per surface point of compare-texturing's measures (all shapes of a scene).
BYTES_PER_SURFACE_POINT = 640
#: Bytes per direction of a look-up table's error measure (mi-envmap lut --count; the
#: peak grew by 172 bytes per direction at 2^22 directions).
BYTES_PER_DIRECTION = 192
#: Bytes per inside test of the polycube's occupancy (counted from the arrays it makes:
#: an int64 count, the comparisons with each ray's crossings, a mask).
BYTES_PER_INSIDE_TEST = 16


def available_memory() -> int:
    """Bytes of memory available to a new allocation now (without swapping)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - no way to tell
        return 1 << 62


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"


def check_memory(need: float, what: str) -> None:
    """InputError unless ``need`` bytes fit the memory available now.

    Parameters
    ----------
    need : float
        Bytes the work needs (an estimate, >= 0).
    what : str
        The work, for the message (e.g. ``"bake of cube at N = 4096"``).
    """
    have = available_memory()
    if need > have:
        raise InputError(f"{what} needs about {_gib(need)} of memory; {_gib(have)} are available "
                         "on this machine (lower the resolution or the samples)")


def check_samples(samples) -> int:
    """Area samples per texel axis: an integer in 1 .. MAX_SAMPLES (InputError otherwise)."""
    if isinstance(samples, bool) or int(samples) != samples or not 1 <= samples <= MAX_SAMPLES:
        raise InputError(f"samples per texel axis must be an integer in 1 .. {MAX_SAMPLES} "
                         f"({MAX_SAMPLES} x {MAX_SAMPLES} per texel at most), got {samples}")
    return int(samples)


def check_grid(param, resolution, samples=None, work: str = "bake"):
    """The parameterization, after checking a face edge (and samples per texel axis) and
    that the work over its texels fits in memory.

    Parameters
    ----------
    param : str or Parameterization
    resolution : int
        Face edge N, in the parameterization's ``min_resolution .. MAX_RESOLUTION``.
    samples : int, optional
        Area samples per texel axis, in ``1 .. MAX_SAMPLES``.
    work : {'bake', 'analysis', 'capture'}
        What is done per texel (see :data:`BYTES_PER_TEXEL`).

    Returns
    -------
    Parameterization

    Raises
    ------
    InputError
        An unknown parameterization, a face edge or samples out of range, or work that
        needs more memory than is available.
    """
    from . import param as params

    p = params.resolve(param)
    p.check_resolution(resolution)
    if samples is not None:
        check_samples(samples)
    texels = p.texel_count(int(resolution))
    check_memory(texels * BYTES_PER_TEXEL[work],
                 f"{work} of {p.name} at N = {int(resolution)} ({texels:,} texels)")
    return p


def check_render(pixels: int, spp: int, what: str) -> None:
    """InputError unless a render of ``pixels`` pixels (or texels) at ``spp`` samples each
    is one Mitsuba can trace and this machine can hold.

    Parameters
    ----------
    pixels : int
        Pixels of the image (width x height), >= 1.
    spp : int
        Samples per pixel, >= 1.
    what : str
        The render, for the message (a scene file, a capture).
    """
    if isinstance(spp, bool) or int(spp) != spp or spp < 1:
        raise InputError(f"{what}: samples per pixel must be an integer >= 1, got {spp}")
    if int(pixels) < 1:
        raise InputError(f"{what}: the image has no pixels (width and height must be >= 1)")
    rays = int(pixels) * int(spp)
    if rays > MAX_RAYS:
        raise InputError(f"{what}: {int(pixels):,} pixels x {int(spp)} samples = {rays:,} rays, more "
                         f"than one render can trace ({MAX_RAYS:,}); lower the samples or the size")
    check_memory(rays * BYTES_PER_RAY + int(pixels) * BYTES_PER_PIXEL,
                 f"{what}: a render of {int(pixels):,} pixels x {int(spp)} samples")


def check_seed(seed, what: str = "--seed") -> int:
    """A render's seed: an integer in ``0 .. MAX_SEED`` (InputError otherwise)."""
    if isinstance(seed, bool) or int(seed) != seed or not 0 <= seed <= MAX_SEED:
        raise InputError(f"{what} must be an integer in 0 .. {MAX_SEED}, got {seed}")
    return int(seed)


def check_count(count, what: str) -> int:
    """A number of points of a measure (directions, samples): an integer in
    ``1 .. MAX_RAYS`` (Dr.Jit's 32-bit indices) whose ``BYTES_PER_DIRECTION`` each fit
    in memory (InputError otherwise)."""
    if isinstance(count, bool) or int(count) != count or not 1 <= count <= MAX_RAYS:
        raise InputError(f"{what} must be an integer in 1 .. {MAX_RAYS:,}, got {count}")
    check_memory(int(count) * BYTES_PER_DIRECTION, f"{what} {int(count):,}")
    return int(count)


def check_texel_budget(texels, what: str) -> int:
    """A texel budget of compare-texturing (each method's texture holds up to that many
    texels): an integer in ``1 .. MAX_RAYS`` whose bake fits in memory."""
    if isinstance(texels, bool) or int(texels) != texels or not 1 <= texels <= MAX_RAYS:
        raise InputError(f"{what} must be an integer in 1 .. {MAX_RAYS:,} texels, got {texels}")
    check_memory(int(texels) * BYTES_PER_TEXEL["bake"], f"{what} {int(texels):,}: a bake of that many texels")
    return int(texels)
