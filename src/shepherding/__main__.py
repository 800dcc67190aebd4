"""``python -m shepherding`` runs the command-line interface."""

import sys

from shepherding.cli import main

sys.exit(main())
