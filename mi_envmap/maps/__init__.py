"""Environment maps as data: the texel grids, their sources and bakes, lookups' storage and samplers."""
