"""``python -m delaycomp``: the same as the ``delaycomp`` script."""

import sys

from .cli import main

sys.exit(main())
