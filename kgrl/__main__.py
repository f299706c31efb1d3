"""``python -m kgrl`` = the ``kgrl`` command."""

import sys

from kgrl.cli import main

sys.exit(main())
