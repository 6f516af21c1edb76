"""``python -m mi_envmap``: the ``mi-envmap`` command line (see :mod:`mi_envmap.cli`)."""

from mi_envmap.entry import main

main()
