"""``python -m cbopt``: the ``cbopt`` command (:mod:`cbopt.cli`) without the console script."""

import sys

from cbopt.cli import main

if __name__ == "__main__":
    sys.exit(main())
