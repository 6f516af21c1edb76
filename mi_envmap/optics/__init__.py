"""Light transport built on the maps: prefiltered reflection, capture from a point, direction look-up tables."""
