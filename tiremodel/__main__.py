"""``python -m tiremodel``: the installed ``tiremodel`` console script, whichever package provides it.

The command line belongs to the application layer above this package; it is
found through the distribution's ``console_scripts`` entry point, so that this
package imports nothing above itself.
"""

import sys
from importlib.metadata import entry_points

_found = entry_points(group="console_scripts", name="tiremodel")
if not _found:
    sys.exit("error: the tiremodel command line is not installed (pip install tiremodel)")
sys.exit(next(iter(_found)).load()())
