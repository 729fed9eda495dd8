"""``python -m omnikick.cli``: the same as the ``omnikick`` command."""

import sys

from omnikick.cli import main

sys.exit(main())
