"""``python -m photokit`` is the ``photokit`` command."""

import sys

from .cli import main

sys.exit(main())
