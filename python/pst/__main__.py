"""`python -m pst`: the `pst` command."""

import sys

from pst.cli import main

# The guard matters: process-parallel evaluation starts workers with `spawn`, which
# re-imports this module in each worker.
if __name__ == "__main__":
    sys.exit(main())
