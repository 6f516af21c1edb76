"""Mitsuba plugin classes of mi-envmap, one per file, shipped as ``mi_envmap.plugins``.

Plugin classes subclass the classes of the Mitsuba variant active when their module
is imported, so these modules are imported by ``mi_envmap.register()`` after the
variant is set, never at package import.
"""
