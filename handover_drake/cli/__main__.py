"""``python -m handover_drake.cli``: the command line."""

import sys

from handover_drake.cli import main

sys.exit(main())
