"""``python -m ssmc``: see :mod:`ssmc.cli`."""
import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
