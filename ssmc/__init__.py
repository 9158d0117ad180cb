"""ssmc: safe sliding mode control, after Gomez, Cruz-Ancona and Fridman.

Data flows one way::

    symbolic problem -> compiled problem -> closed loop -> trajectory -> metrics / figures

The symbolic core (:mod:`ssmc.systems`, :mod:`ssmc.energy`, :mod:`ssmc.manifold`) holds every
expression once, in sympy.  :mod:`ssmc.codegen` turns those expressions into numeric code,
:mod:`ssmc.simulate` integrates the closed loop and :mod:`ssmc.metrics` judges it.
"""
__version__ = "0.1.0"


def _library_config_dirs():
    """Matplotlib keeps its font cache under ``~/.config/matplotlib``; where HOME cannot be
    written, point ``MPLCONFIGDIR`` at a private temporary directory with a one-line notice
    (instead of matplotlib's multi-line warning).  The generated modules and numba's
    compilations of them live in :func:`ssmc.codegen.cache_dir`, which has its own fallback."""
    import os

    if os.environ.get("MPLCONFIGDIR"):
        return
    base = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    probe = os.path.abspath(os.path.join(base, "matplotlib"))
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if os.path.isdir(probe) and os.access(probe, os.W_OK | os.X_OK):
        return
    import sys
    import tempfile

    alt = tempfile.mkdtemp(prefix="ssmc-matplotlib-")
    os.environ["MPLCONFIGDIR"] = alt
    print(f"ssmc: matplotlib's config directory under {base} is not writable; using {alt} for this process",
          file=sys.stderr)


_library_config_dirs()
