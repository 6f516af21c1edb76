"""
One environment in every parameterization
=========================================

``mi_envmap.bake`` resamples a source (here the built-in test environment: a sky, a
ground with stripes and a small sun) into each parameterization at the same face edge
N, and ``mi_envmap.io.maps.pack_layout`` lays its faces out as its file would hold them
(the cube as a horizontal cross, the dual paraboloid side by side). The unused corners
of the disc layouts stay black.
"""

import matplotlib.pyplot as plt
import numpy as np

import mi_envmap

mi_envmap.set_variant("llvm_ad_rgb")
from mi_envmap.maps.envmap import bake, load_source  # noqa: E402 - after the variant
from mi_envmap.io.maps import layouts_for, pack_layout  # noqa: E402

source = load_source("builtin:test")
names = list(mi_envmap.PARAMETERIZATIONS)
fig, axes = plt.subplots(2, (len(names) + 1) // 2, figsize=(12, 5))
for ax, name in zip(axes.flat, names):
    env = bake(source, name, 32)
    image = pack_layout(name, layouts_for(name)[0], env.texels)[0]
    ax.imshow(np.clip(image / (1 + image), 0, 1) ** (1 / 2.2))  # Reinhard, then gamma
    ax.set_title(f"{name}: {env.texel_count:,} texels")
    ax.axis("off")
for ax in axes.flat[len(names):]:
    ax.axis("off")
fig.tight_layout()
