"""What ties the package to Mitsuba: the plugin toolkit and registry, scene loading, rendering, cameras, meshes, spectra."""
