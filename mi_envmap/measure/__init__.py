"""What the package measures: the figure registry, image metrics, aliasing, direction-space error, statistics, texel analysis, heatmaps."""
