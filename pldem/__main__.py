"""``python -m pldem ...``: the same as the ``pldem`` script."""

import sys

from pldem.cli import main

sys.exit(main())
