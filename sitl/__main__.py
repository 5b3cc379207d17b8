"""``python -m sitl``: the bundled simulator."""

import sys

from sitl.cli import main

sys.exit(main(prog="python -m sitl"))
