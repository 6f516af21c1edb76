"""``python -m mi_envmap``: the ``mi-envmap`` command line (see :mod:`mi_envmap.cli`)."""

import sys

from mi_envmap.cli import main

sys.exit(main())
