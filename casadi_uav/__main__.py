"""``python -m casadi_uav``: the ``casadi-uav`` command line (:mod:`casadi_uav.launch`)."""

import sys

from .launch import main

if __name__ == "__main__":
    sys.exit(main())
