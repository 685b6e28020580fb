"""``python -m vehicle_sim``: the ``vehicle-sim`` command."""

import sys

from vehicle_sim.cli import main

sys.exit(main())
