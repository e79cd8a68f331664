"""``python -m epivs_mj`` is the ``epivs-mj`` command."""

import sys

from .cli import main

sys.exit(main())
