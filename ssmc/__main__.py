"""``python -m ssmc``: see :mod:`ssmc.cli`."""
import sys

from .cli import main

sys.exit(main())
