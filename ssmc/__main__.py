"""``python -m ssmc``: see :mod:`ssmc.cli`."""
import sys

try:
    from .cli import main
except KeyboardInterrupt:   # Ctrl-C while the package is still being imported: one line, as later
    print("ssmc: interrupted (SIGINT); no partial file left behind", file=sys.stderr)
    sys.exit(130)

if __name__ == "__main__":
    status = main()
    # The command is done and its output flushed.  The interpreter's last garbage collections over
    # sympy's, scipy's and numba's objects would take another 0.4-0.7 s here, for nothing: freeze
    # them (the exit handlers still run, the streams are still flushed, exit status unchanged).
    import gc

    gc.freeze()
    sys.exit(status)
