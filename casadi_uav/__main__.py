"""``python -m casadi_uav``: the ``casadi-uav`` command line (:mod:`casadi_uav.cli`)."""

import sys

from .cli import main

sys.exit(main())
