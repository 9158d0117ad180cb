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
#: are compared everywhere.  docs/guarantees.md lists them with these reasons.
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
    "fig_fl_inputs": "chapter 12: the inputs of safe SMC and of the CBF-QP with the unit-vector term "
                     "chatter; their switching instants follow the last bits",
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


#: The committed result of the digits study, whose ``study.images_that_vary`` names the figures
#: (``notebook:glue name``) whose pixels changed under 1e-12 perturbations of the inputs.
DIGITS_FILE = Path(__file__).resolve().parents[1] / "ssmc" / "book" / "digits.json"


@functools.lru_cache(maxsize=None)
def perturbation_sensitive_figures(path=str(DIGITS_FILE)):
    """``{notebook: {glue name, ...}}`` of the figures the digits study saw change under 1e-12
    perturbations (empty when the record is missing)."""
    import json

    try:
        varying = json.loads(Path(path).read_text(encoding="utf-8")).get("study", {}).get("images_that_vary", {})
    except (OSError, ValueError, AttributeError):
        return {}
    out = {}
    for key in varying:
        nb, _, name = str(key).partition(":")
        out.setdefault(nb, set()).add(name)
    return out


def _without_excluded_images(outputs, also=()):
    out = []
    for o in outputs:
        meta = o.get("metadata") or {}
        name = meta.get("scrapbook", {}).get("name") if isinstance(meta, dict) else None
        if (name in PORTABLE_IMAGE_EXCLUSIONS or name in also) and isinstance(o.get("data"), dict):
            o = copy.deepcopy(o)
            o["data"] = {k: v for k, v in o["data"].items() if not k.endswith(IMAGE_KEYS)}
        out.append(o)
    return out


#: Away from the machine that executed a notebook (and not under ``make test-portable``), a figure
#: outside :data:`PORTABLE_IMAGE_EXCLUSIONS` is compared to the eye, not byte for byte: the same
#: size, and at most ``EYE_FRACTION`` of its pixels differ, by more than ``EYE_LEVELS`` levels in
#: some channel.  Under 1e-12 perturbations the digits study sees most figures change a few bytes
#: (``study.images_that_vary`` in ``ssmc/book/digits.json``): a vertex rounded to the other side
#: of a 2^-20 grid line moves a line's antialiasing by a level.  A different curve changes far more.
EYE_LEVELS = 16
EYE_FRACTION = 0.002


def same_to_the_eye(png_a, png_b, levels=EYE_LEVELS, fraction=EYE_FRACTION):
    """Whether two PNGs (base64 text or bytes) have one size and differ by more than ``levels``
    in at most ``fraction`` of their pixels."""
    import base64
    import io

    import numpy as np
    from PIL import Image

    def pixels(png):
        raw = base64.b64decode("".join(png)) if isinstance(png, (str, list)) else png
        return np.asarray(Image.open(io.BytesIO(raw)).convert("RGBA"), dtype=np.int16)
    a, b = pixels(png_a), pixels(png_b)
    if a.shape != b.shape:
        return False
    off = np.any(np.abs(a - b) > levels, axis=-1)
    return float(off.mean()) <= fraction


def eye_matched(test, ref):
    """``test`` with each image that matches its stored counterpart to the eye replaced by the
    stored bytes (so nbval's byte comparison passes it); an image that does not match is kept."""
    out = []
    for o_test, o_ref in zip(test, ref):
        d_t, d_r = o_test.get("data"), o_ref.get("data")
        if isinstance(d_t, dict) and isinstance(d_r, dict):
            keys = [k for k in d_t if k.endswith(IMAGE_KEYS) and k in d_r and d_t[k] != d_r[k]]
            if keys and all(k.endswith("png") and same_to_the_eye(d_t[k], d_r[k]) for k in keys):
                o_test = copy.deepcopy(o_test)
                for k in keys:
                    o_test["data"][k] = d_r[k]
        out.append(o_test)
    return out + list(test[len(ref):])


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
        # another machine: neither the chattering figures nor those whose pixels the digits study
        # saw change under 1e-12 perturbations are compared, the others to the eye (EYE_LEVELS);
        # under make test-portable, every figure but the chattering ones byte for byte
        also = () if portable_mode() else perturbation_sensitive_figures().get(self.fspath.basename, set())
        test, ref = _without_excluded_images(test, also), _without_excluded_images(ref, also)
        if not portable_mode():
            test = eye_matched(test, ref)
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
