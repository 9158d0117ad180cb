"""``python -m ssmc``: see :mod:`ssmc.cli`."""
import sys

try:
    from .cli import main
except KeyboardInterrupt:   # Ctrl-C while the package is still being imported: one line, as later
    print("ssmc: interrupted (SIGINT); no partial file left behind", file=sys.stderr)
    sys.exit(130)

if __name__ == "__main__":
    sys.exit(main())
