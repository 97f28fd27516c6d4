"""``python -m grasp_mujoco``: the plant process (see :mod:`grasp_mujoco.cli`)."""

import sys

from .cli import main

sys.exit(main())
