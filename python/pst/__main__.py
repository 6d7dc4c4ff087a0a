"""`python -m pst`: the `pst` command."""

import sys

from pst.cli import main

sys.exit(main())
