"""
Texel solid angles
==================

What ``mi-envmap analyze`` tabulates: each texel's exact solid angle, here drawn over
the map as its file lays it out, relative to the mean (1: a texel of average size).
The equal-area map and the sphere map keep every texel's share of the sphere; the
lat-long map's texels shrink to slivers at the poles.
"""

import matplotlib.pyplot as plt
import numpy as np

import mi_envmap

mi_envmap.set_variant("llvm_ad_rgb")
from mi_envmap.maps.envmap import EnvMap  # noqa: E402 - after the variant
from mi_envmap.io.maps import layouts_for, pack_layout  # noqa: E402

names = ("latlong", "sphere", "cube", "equiarea")
fig, axes = plt.subplots(1, len(names), figsize=(13, 3.4))
for ax, name in zip(axes, names):
    p = mi_envmap.PARAMETERIZATIONS[name]
    env = EnvMap(name, np.zeros((*p.shape(16), 3), np.float32))
    omega = env.solid_angles()
    relative = omega / omega[omega > 0].mean()
    image = pack_layout(name, layouts_for(name)[0], np.repeat(relative[..., None], 3, axis=-1))[0][..., 0]
    shown = ax.imshow(np.where(image > 0, image, np.nan), cmap="viridis")
    fig.colorbar(shown, ax=ax, shrink=0.8)
    ax.set_title(f"{name} (N = 16)")
    ax.axis("off")
fig.tight_layout()
