"""Sample weights and lost samples of every emitter plugin against Mitsuba's ``envmap``.

Mitsuba's own envmap test (src/emitters/tests/test_envmap.py upstream) bounds the
sample weights on a sparse map, one texel of 100 x 10 lit, with 102400 samples of
``mi.PCG32``. The same draws here, through ``mi_envmap.measure.sample_weights.weight_table``:

* table 1, the sparse map (``envmap`` on the image itself, each plugin on its bake at
  ``--resolution``): max / min of the luminance of the nonzero weights;
* table 2, a constant map at N = 2, 8 and 32: the same spread and the fraction of
  samples lost (zero weight although every direction is lit).

    python bench/sampling.py [--resolution 32]

Goal: spread <= 1.10 on the sparse map at N = 32, nothing lost.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mi_envmap import _runtime  # noqa: E402  (before drjit: picks a libLLVM >= 16)

GOAL_SPREAD = 1.10
CONSTANT_RESOLUTIONS = (2, 8, 32)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--resolution", type=int, default=32, help="face edge of the sparse bakes (default 32)")
    parser.add_argument("--variant", default=None, help="Mitsuba variant (default llvm_ad_rgb)")
    args = parser.parse_args(argv)
    variant = _runtime.set_variant(args.variant)
    from mi_envmap.measure.sample_weights import weight_table

    print(f"variant {variant}; 102400 samples of mi.PCG32 per emitter")
    sparse = weight_table("sparse", args.resolution)
    print(f"\nsparse map (100 x 10, one texel lit), plugins at N = {args.resolution}\n")
    print("| emitter | weight max/min | lost |")
    print("|---|---|---|")
    for name, s in sparse.items():
        print(f"| {'Mitsuba `envmap` (the image)' if name == 'envmap' else f'`{name}`'} | {s.spread:.4f} | {s.wasted:.4f} |")
    constant = {n: weight_table("constant", n) for n in CONSTANT_RESOLUTIONS}
    print("\nconstant map (weight max/min, lost)\n")
    print("| emitter | " + " | ".join(f"N = {n}" for n in CONSTANT_RESOLUTIONS) + " |")
    print("|---|" + "---|" * len(CONSTANT_RESOLUTIONS))
    for name in sparse:
        cells = [f"{t[name].spread:.4f}, {t[name].wasted:.4f}" if name in t else "-"
                 for t in constant.values()]
        print(f"| {'Mitsuba `envmap`' if name == 'envmap' else f'`{name}`'} | " + " | ".join(cells) + " |")
    bad = [f"{k} spread {s.spread:.4f} > {GOAL_SPREAD}" for k, s in sparse.items() if not s.spread <= GOAL_SPREAD]
    bad += [f"{k} loses {s.wasted:.4f} at N = {n}" for n, t in constant.items() for k, s in t.items() if s.wasted > 0]
    print(f"\ngoal: sparse-map spread <= {GOAL_SPREAD} at N = {args.resolution}, no sample lost")
    print("all goals met" if not bad else "missed: " + "; ".join(bad))
    return 0


if __name__ == "__main__":
    sys.exit(main())
