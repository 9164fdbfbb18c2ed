"""``mpirun -n N python -m pldem.parallel run CASE``."""

import sys

from pldem.parallel.cli import main

sys.exit(main())
