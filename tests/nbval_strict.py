"""pytest plugin for nbval on the book: check everything the book renders from stored outputs.

Loaded by ``make nbval`` with ``-p tests.nbval_strict``.  The book is built with
``execute_notebooks: off`` (it renders the outputs stored in book/*.ipynb), and
``make book`` trusts those outputs only after nbval passed (see .ci/verify_stamp.py).
nbval 0.11 on its own leaves three holes through which a stale stored output could reach
the book; this plugin closes them:

* it ignores output metadata, i.e. the *name* under which ``glue`` stored a value
  (``metadata.scrapbook.name``): a renamed glue key would keep rendering the old value.
  Here the ordered list of glue names of each cell must match the fresh run's;
* it ignores plain ``image/png`` / ``image/jpeg`` outputs (unless run with nbdime).  Here
  they are compared byte for byte, like the glued images nbval already compares
  (``application/papermill.record/image/png``);
* it runs but does not compare a cell stored without an execution count, and it does not
  compare cells marked ``NBVAL_IGNORE_OUTPUT`` / ``NBVAL_SKIP`` (or the matching tags).
  Here such a cell fails: every stored output the book shows must have been checked.
"""
from __future__ import annotations

import copy
import functools
import os
from pathlib import Path

from nbval.plugin import IPyNbCell, NbCellError

IMAGE_KEYS = ("image/png", "image/jpeg")

#: Glued figures that are compared byte for byte only in the floating-point environment that
#: executed their notebook (``book/executed_on.json``, written by ``dev/execute.py``): each draws
#: a chattering trajectory whose pixels follow the last bits of libm.  Under ``make
#: test-portable`` (``SSMC_NBVAL_PORTABLE=1``), and on any machine whose fingerprint
#: (:func:`ssmc.memo.fingerprint`) differs, their pixels are not compared; their glued numbers
#: are compared everywhere.  The README lists them with these reasons.
PORTABLE_IMAGE_EXCLUSIONS = {
    "fig1": "chapter 2, Figure 1: the SMC-without-phi run chatters along dD and enters D at a time "
            "that depends on the last bits",
    "fig_ex3_time": "chapter 7, Figure 6: Example 3's runs slide from t = 0.05 s on; the chattering "
                    "iterates differ at the chattering scale (1e-3) between environments",
    "fig_ex3_space": "chapter 7, Figure 7: the same runs in space",
    "fig_ex3_channels": "chapter 7: the same runs, per input channel",
    "fig_errata_signed": "chapter 8: eq. (14) with +k diverges and with -k chatters; both paths follow "
                         "the last bits",
    "fig_maps_runs": "chapter 9: single runs from a cell whose verdict changes with the step; their "
                     "chattering paths follow the last bits",
}


def portable_mode():
    """True under ``make test-portable``."""
    return os.environ.get("SSMC_NBVAL_PORTABLE") == "1"


#: Where ``dev/execute.py`` records which environment executed each notebook.
EXECUTED_ON = Path(__file__).resolve().parents[1] / "book" / "executed_on.json"


def executed_here(notebook, record=None):
    """Whether ``notebook`` (a file name) was executed in an environment with this one's
    floating-point fingerprint, by ``record`` (default: ``book/executed_on.json``).  ``False``
    when the record is missing or does not name the notebook: nothing says the stored pixels
    come from here."""
    from ssmc import memo

    return _recorded(str(Path(record) if record is not None else EXECUTED_ON)).get(notebook) == memo.fingerprint()


@functools.lru_cache(maxsize=None)
def _recorded(path):
    """``{notebook: fingerprint}`` of the record at ``path`` (read once per process; empty when
    the record is missing or damaged)."""
    import json

    try:
        notebooks = json.loads(Path(path).read_text(encoding="utf-8")).get("notebooks", {})
    except (OSError, ValueError, AttributeError):
        return {}
    return notebooks if isinstance(notebooks, dict) else {}


def image_exclusions_apply(notebook):
    """Whether the figures of :data:`PORTABLE_IMAGE_EXCLUSIONS` skip the byte comparison for
    ``notebook``: under ``make test-portable``, or where the notebook was not executed here."""
    return portable_mode() or not executed_here(notebook)


def _without_excluded_images(outputs):
    out = []
    for o in outputs:
        meta = o.get("metadata") or {}
        name = meta.get("scrapbook", {}).get("name") if isinstance(meta, dict) else None
        if name in PORTABLE_IMAGE_EXCLUSIONS and isinstance(o.get("data"), dict):
            o = copy.deepcopy(o)
            o["data"] = {k: v for k, v in o["data"].items() if not k.endswith(IMAGE_KEYS)}
        out.append(o)
    return out


def glue_names(outputs) -> list[str]:
    """The glue (scrapbook) names of ``outputs``, in order."""
    names = []
    for out in outputs:
        meta = out.get("metadata") or {}
        if isinstance(meta, dict) and isinstance(meta.get("scrapbook"), dict):
            names.append(str(meta["scrapbook"].get("name")))
    return names


def unverifiable(cell, options) -> str | None:
    """Why nbval would not check this stored cell's outputs, or None."""
    if options.get("skip"):
        return "is marked NBVAL_SKIP / nbval-skip"
    if not options.get("check", True):
        return "is marked NBVAL_IGNORE_OUTPUT / nbval-ignore-output"
    if cell.get("execution_count") is None and cell.get("source", "").strip():
        return "is stored unexecuted (no execution count), so nbval would not compare its outputs"
    return None


# nbval's own methods (kept on the class, so importing this module twice cannot wrap twice)
_orig_compare = IPyNbCell.__dict__.get("_nbval_compare_outputs", IPyNbCell.compare_outputs)
_orig_runtest = IPyNbCell.__dict__.get("_nbval_runtest", IPyNbCell.runtest)


def _compare_outputs(self, test, ref, skip_compare=None):
    skip = tuple(k for k in (skip_compare or self.parent.skip_compare) if k not in IMAGE_KEYS)
    if image_exclusions_apply(self.fspath.basename):
        test, ref = _without_excluded_images(test), _without_excluded_images(ref)
    if not _orig_compare(self, test, ref, skip):
        return False
    fresh, stored = glue_names(test), glue_names(ref)
    if fresh != stored:
        self.comparison_traceback.append(
            "glue names differ (the book would render the stored values under stale names):\n"
            f"  stored: {stored}\n  fresh:  {fresh}")
        return False
    return True


def _runtest(self):
    why = unverifiable(self.cell, self.options)
    if why is not None:
        raise NbCellError(self.cell_num, f"{self.fspath.basename} cell {self.cell_num} {why}; the book "
                          "renders stored outputs (execute_notebooks: off), so every code cell must be "
                          "executed and compared by nbval", self.cell.source)
    return _orig_runtest(self)


def pytest_configure(config):
    IPyNbCell._nbval_compare_outputs = _orig_compare
    IPyNbCell._nbval_runtest = _orig_runtest
    IPyNbCell.compare_outputs = _compare_outputs
    IPyNbCell.runtest = _runtest
