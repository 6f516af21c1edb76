"""Derivatives of the texel storage: how gradients reach the texels a plugin exposes.

Every lookup of the package reads a flat storage made on the host from the texels: each
mip level (a solid-angle-weighted downsampling of the one below) padded by its
parameterization's border (seam copies, fold mirrors, corner means, the dilated rim of
the disc layouts). All of that is *linear* in the texels, so the storage is ``S @ t`` for
a sparse matrix ``S``. Its value stays the host's (one way to fill a storage); only its
derivative comes from ``S``: :func:`with_derivative` attaches ``S @ (t - detach(t))``, zero
in value, to it, so that Dr.Jit's AD carries the gradient of every gathered storage texel
back onto the texels it was made of (forward and reverse mode).

``S`` is found from the host functions themselves (:func:`sparse_matrix`), without a
second implementation of any border rule: they are applied to probe images whose
channels tag each texel (a colour class, its index, a random check value), read back one
source per output and colour class, and verified; an output that mixes two sources of one
class is probed again under another colouring.
"""

from __future__ import annotations

import collections
from typing import Callable, Sequence

import drjit as dr
import mitsuba as mi
import numpy as np
import scipy.sparse as sp

#: Colouring window: texels closer than this along both axes of a face never share a class.
WINDOW = 6
#: Colourings tried before an output that mixes sources is declared unresolvable.
MAX_ROUNDS = 48
#: Probe values held at once (float64), in colour classes per call.
_PROBE_BUDGET = 2 ** 24


def _class_of(shape, rng, attempt: int) -> tuple[np.ndarray, int]:
    """(colour class of every texel of ``shape`` (faces, H, W), class count). Attempt 0: one
    class (resolves every output that copies or scales one texel, most of any storage);
    then (row, col) modulo WINDOW, each face shifted at random from attempt 2 on (sources
    on different faces)."""
    faces, h, w = shape
    if attempt == 0:
        return np.zeros(faces * h * w, dtype=np.int64), 1
    face, row, col = np.unravel_index(np.arange(faces * h * w), shape)
    shifted = attempt > 1
    dy = rng.integers(0, WINDOW, faces) if shifted else np.zeros(faces, dtype=np.int64)
    dx = rng.integers(0, WINDOW, faces) if shifted else np.zeros(faces, dtype=np.int64)
    return ((row + dy[face]) % WINDOW) * WINDOW + (col + dx[face]) % WINDOW, WINDOW ** 2


def _probe(fn, shape, cls: np.ndarray, check: np.ndarray, classes: range) -> np.ndarray:
    """fn applied to the probe of ``classes``: (outputs, len(classes), 3) of summed weight,
    weighted index and weighted check value per output and class."""
    n = cls.size
    probe = np.zeros((n, len(classes), 3))
    mine = np.flatnonzero((cls >= classes.start) & (cls < classes.stop))
    slot = cls[mine] - classes.start
    probe[mine, slot, 0] = 1.0
    probe[mine, slot, 1] = mine
    probe[mine, slot, 2] = check[mine]
    out = np.asarray(fn(probe.reshape(*shape, len(classes) * 3)), dtype=np.float64)
    return out.reshape(-1, len(classes), 3)


def _read_sources(out: np.ndarray, cls: np.ndarray, check: np.ndarray, classes: range):
    """Per output and class of a probe: (source index, weight, verified). A class without
    a source reads weight 0 and counts as verified."""
    weight, tagged, checked = out[..., 0], out[..., 1], out[..., 2]
    scale = np.abs(weight) + np.abs(checked)
    empty = (np.abs(weight) + np.abs(tagged) + np.abs(checked)) <= 1e-12
    source = np.rint(np.divide(tagged, weight, out=np.zeros_like(tagged), where=weight != 0.0))
    source = np.clip(source, 0, cls.size - 1).astype(np.int64)
    ok = ((weight != 0.0) & (cls[source] == np.arange(classes.start, classes.stop)[None, :])
          & (np.abs(checked - weight * check[source]) <= 1e-9 * scale)
          & (np.abs(tagged - weight * source) <= 1e-9 * (np.abs(tagged) + 1.0)))
    return source, np.where(empty, 0.0, weight), ok | empty


def sparse_matrix(fn: Callable[[np.ndarray], np.ndarray], shape: Sequence[int]) -> sp.csr_matrix:
    """The matrix of a linear map of texels, found by probing it.

    Parameters
    ----------
    fn : callable
        A linear map of texel arrays (faces, H, W, C) -> (..., C), the same for every
        channel (a pad, a downsampling), each output a combination of a few texels, those
        of one face lying within WINDOW - 1 rows and columns of each other. It must keep
        float64.
    shape : (faces, H, W)
        The texel grid it takes.

    Returns
    -------
    scipy.sparse.csr_matrix
        (outputs, faces * H * W): output k of fn is ``M[k] @ texels`` (flat, row major).
    """
    shape = tuple(int(s) for s in shape)
    n = int(np.prod(shape))
    rng = np.random.default_rng(0)
    check = rng.uniform(1.0, 2.0, n)
    chunk = max(1, _PROBE_BUDGET // (3 * n))
    rows, cols, vals, todo = [], [], [], None
    for attempt in range(MAX_ROUNDS):
        cls, count = _class_of(shape, rng, attempt)
        parts = [_read_sources(_probe(fn, shape, cls, check, classes), cls, check, classes)
                 for classes in (range(c, min(c + chunk, count)) for c in range(0, count, chunk))]
        source, weight, ok = (np.concatenate(x, axis=1) for x in zip(*parts))
        todo = np.ones(len(ok), dtype=bool) if todo is None else todo
        done = todo & ok.all(axis=1)
        k, c = np.nonzero(done[:, None] & (weight != 0.0))
        rows.append(k)
        cols.append(source[k, c])
        vals.append(weight[k, c])
        todo &= ~done
        if not todo.any():
            break
    else:
        raise RuntimeError(f"sparse_matrix: {int(todo.sum())} output(s) of {fn} mix too many texels to probe")
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(len(todo), n))


def mip_storage_matrix(shapes: Sequence[tuple], pad: Callable, downsample: Callable) -> sp.csr_matrix:
    """The matrix of a padded mip chain's flat storage, ``[pad(level 0), pad(level 1), ...]``
    with level l + 1 = ``downsample(level l)``, in terms of level 0's texels (rows: storage
    texels; columns: level-0 texels; both flat, row major)."""
    to_level = sp.identity(int(np.prod(shapes[0])), format="csr")
    blocks = []
    for i, shape in enumerate(shapes):
        if i > 0:
            to_level = sparse_matrix(downsample, shapes[i - 1]) @ to_level
        blocks.append(sparse_matrix(pad, shape) @ to_level)
    return sp.vstack(blocks, format="csr")


class by_identity:
    """A key part that stands for one object (by identity, kept alive with the key), for
    objects that are not hashable themselves."""

    __slots__ = ("obj",)

    def __init__(self, obj):
        self.obj = obj

    def __hash__(self):
        return id(self.obj)

    def __eq__(self, other):
        return isinstance(other, by_identity) and other.obj is self.obj


_entries: collections.OrderedDict = collections.OrderedDict()
_ENTRIES_KEPT = 32


def _jit_entries(key, matrix_fn):
    """(rows, columns, weights, shape) of ``matrix_fn()`` as Dr.Jit arrays, made once per
    key (the last few kept)."""
    if key not in _entries:
        coo = matrix_fn().tocoo()
        _entries[key] = (mi.UInt32(coo.row.astype(np.uint32)), mi.UInt32(coo.col.astype(np.uint32)),
                         mi.Float(coo.data.astype(np.float32)), coo.shape)
        while len(_entries) > _ENTRIES_KEPT:
            _entries.popitem(last=False)
    _entries.move_to_end(key)
    return _entries[key]


def with_derivative(storage: mi.Float, tensor: mi.TensorXf, key, matrix_fn: Callable[[], sp.spmatrix]) -> mi.Float:
    """``storage`` (flat, texel-major, channels last) with the derivative of ``S @ tensor``.

    Parameters
    ----------
    storage : mi.Float
        The storage's value, made on the host from ``tensor``'s texels.
    tensor : mi.TensorXf
        The texels (faces, H, W, C) the plugin exposes; returned unchanged in value when
        it is not attached to the AD graph.
    key : hashable
        What ``S`` depends on (the texel grid, the parameterization, the mip levels).
    matrix_fn : callable
        Makes ``S`` (storage texels x tensor texels) when ``key`` is new.

    Returns
    -------
    mi.Float
        ``storage``, plus ``S @ (tensor - detach(tensor))``: zero in value, carrying the
        gradient both ways between storage and texels.
    """
    if not dr.grad_enabled(tensor):
        return storage
    rows, cols, weights, (count, n) = _jit_entries(key, matrix_fn)
    channels = int(tensor.shape[-1])
    flat = tensor.array
    delta = flat - dr.detach(flat)
    out = dr.zeros(mi.Float, count * channels)
    for c in range(channels):
        # indices in range by construction: columns < n texels, rows < count storage texels
        taken = dr.gather(mi.Float, delta, cols * channels + c) * weights
        dr.scatter_reduce(dr.ReduceOp.Add, out, taken, rows * channels + c)
    return storage + out
