"""``python -m cosim.schema --markdown``: the system-file reference of the README, from the schema table."""

import sys

from . import main

sys.exit(main(sys.argv[1:]))
