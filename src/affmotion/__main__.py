"""``python -m affmotion``: the same as the ``affmotion`` command."""

import sys

from .cli import main

sys.exit(main())
