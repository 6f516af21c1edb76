"""
A mirror ball lit by two emitters
=================================

The same scene, written as a Python dictionary for ``mi_envmap.load_dict``, lit once by
``latlong_envmap`` (the map and the sampling of Mitsuba's own ``envmap``) and once by
``sphere_envmap``, at about the same texel count (1,058 and 1,024 texels). The sphere
map stretches its texels towards its singular direction, behind the ball as the map
sees it: the background shows it as streaks.
"""

import matplotlib.pyplot as plt
import numpy as np

import mi_envmap

mi_envmap.set_variant("llvm_ad_rgb")
import mitsuba as mi  # noqa: E402 - after the variant


def scene(emitter: dict) -> dict:
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 4},
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 96, "height": 96},
                   "sampler": {"type": "independent", "sample_count": 16}},
        "ball": {"type": "sphere", "bsdf": {"type": "conductor"}},
        "environment": emitter,
    }


emitters = {
    "latlong_envmap, N = 23": {"type": "latlong_envmap", "source": "builtin:test", "resolution": 23},
    "sphere_envmap, N = 32": {"type": "sphere_envmap", "source": "builtin:test", "resolution": 32},
}
fig, axes = plt.subplots(1, len(emitters), figsize=(8, 4))
for ax, (title, emitter) in zip(axes, emitters.items()):
    image = np.asarray(mi.render(mi_envmap.load_dict(scene(emitter)), seed=0))
    ax.imshow(np.clip(image / (1 + image), 0, 1) ** (1 / 2.2))
    ax.set_title(title)
    ax.axis("off")
fig.tight_layout()
