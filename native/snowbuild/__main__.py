"""``python3 -m snowbuild``: the command line (see snowbuild.cli)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
