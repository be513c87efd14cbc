"""``python -m wmpc_fmi.cli``: the same as the ``wmpc`` console script."""

import sys

from . import main

sys.exit(main())
