"""``python -m tiremodel``: the same as the ``tiremodel`` console script."""

import sys

from .cli import main

sys.exit(main())
