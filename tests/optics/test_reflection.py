"""What the glossy prefilter (mi_envmap.optics.reflection.prefilter_ggx) proves: its loop over the
GGX samples sums what the samples, unrolled, sum; and one kernel serves every roughness and
every map size, so that a scene of rough reflection maps compiles it once (unrolled, each
roughness compiled a kernel of 64 mip-mapped lookups: 90-100 s of CPU each with an empty
kernel cache)."""

from __future__ import annotations

import math
import os

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap.maps.envmap import EnvMap, bake
from mi_envmap.optics import reflection
from support import launched_kernels


def random_map(name: str, n: int, seed: int = 0) -> EnvMap:
    from mi_envmap.param import get
    shape = get(name).shape(n)
    return EnvMap(name, np.random.default_rng(seed).random((*shape, 3)).astype(np.float32))


def unrolled_prefilter(env: EnvMap, alpha: float, samples: int, resolution: int) -> np.ndarray:
    """The prefilter as the samples' sum written out, one lookup per sample in Python (its
    form before the loop)."""
    a2 = alpha * alpha

    def convolved(r):
        n = dr.normalize(r)
        frame = mi.Frame3f(n)
        acc, wsum = dr.zeros(mi.Color3f, dr.width(r)), dr.zeros(mi.Float, dr.width(r))
        for k in range(samples):
            u1 = (k + 0.5) / samples
            cos2 = (1.0 - u1) / (1.0 + (a2 - 1.0) * u1)
            cos_h, sin_h = math.sqrt(cos2), math.sqrt(max(0.0, 1.0 - cos2))
            phi = 2.0 * math.pi * int(f"{k:032b}"[::-1], 2) / 2.0 ** 32
            h = frame.to_world(mi.Vector3f(sin_h * math.cos(phi), sin_h * math.sin(phi), cos_h))
            l = 2.0 * dr.dot(n, h) * h - n
            d = a2 / (math.pi * (cos2 * (a2 - 1.0) + 1.0) ** 2)
            w = dr.maximum(dr.dot(n, l), 0.0)
            acc += env.eval(dr.normalize(l), "mipmap", mi.Float(4.0 / (samples * d))) * w
            wsum += w
        return acc * dr.rcp(dr.maximum(wsum, 1e-20))

    return bake(convolved, env.param, resolution, samples=1, to_world=env.to_world).texels


@pytest.mark.parametrize("name, alpha", [("cube", 0.05), ("octahedral", 0.4)])
def test_1_the_loop_sums_what_the_unrolled_samples_sum(name, alpha):
    """Within float32 rounding of the same sums (control: the unrolled sum at another
    roughness is far off)."""
    env = random_map(name, 16)
    looped = reflection.prefilter_ggx(env, alpha, samples=8)
    n = looped.resolution
    assert np.allclose(looped.texels, unrolled_prefilter(env, alpha, 8, n), rtol=1e-5, atol=1e-6)
    assert not np.allclose(looped.texels, unrolled_prefilter(env, 2 * alpha, 8, n), rtol=1e-2, atol=1e-3)


@pytest.mark.skipif(os.environ.get("MI_ENVMAP_JIT_DEBUG") == "1",
                    reason="Dr.Jit's debug mode writes each array's size into its bounds checks")
def test_2_one_kernel_for_every_roughness_and_size():
    """The prefilter at alpha 0.02 on a cube map of 8² per face launches the kernels it
    launches at alpha 0.3 on 16²: neither is a constant in them. Control: another sample
    count (the loop's bound, a constant) launches another kernel."""
    def kernels(alpha, n, samples=64):
        return launched_kernels(lambda: mi.Float(
            reflection.prefilter_ggx(random_map("cube", n, seed=n), alpha, samples=samples).texels.ravel()))

    first = kernels(0.02, 8)
    assert first and kernels(0.3, 16) == first
    assert kernels(0.02, 8, samples=48) != first
