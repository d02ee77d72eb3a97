"""`python -m sctm_cosim`: the same command line as `sctm-cosim`."""

import sys

from .cli import main

sys.exit(main(prog="python -m sctm_cosim"))
