"""``python -m delaycomp.cli``: the same as the ``delaycomp`` script."""

import sys

from . import main

sys.exit(main())
