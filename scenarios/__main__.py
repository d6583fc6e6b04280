"""``python -m scenarios``: the ``tiremodel`` command line."""

import sys

from .cli import main

sys.exit(main())
