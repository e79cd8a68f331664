"""``python -m epivs_mj`` is the ``epivs-mj`` command."""

import sys

from epivs_mj.cli import main

if __name__ == "__main__":  # not when a spawned process (the render worker) imports it
    sys.exit(main())
