"""The digits study: which digits of every number the book prints hold on any machine.

Executes the notebooks several times: once unperturbed and ``--seeds`` times with every numeric
input perturbed by a relative 1e-12 (:mod:`ssmc.digits`, ``SSMC_PERTURB_SEED``), in the machine's
default floating-point environment and in a second one (``SECOND_ENV``: glibc's libm and numpy's
SIMD kernels on other code paths, as on another CPU); on a CPU with AVX-512, also with numpy's
AVX2 kernels (``NO_AVX512_ENV``, ``--envs default second no-avx512``).  Each pass records the CPU
it ran on (``study.passes`` in the result).  Every glued value is recorded
(``SSMC_DIGITS_RECORD``); for each key the study keeps the range of the values over all runs
and the text the rule of :func:`ssmc.digits.shown` prints for it, and writes them to
``ssmc/book/digits.json``, which the chapters read when they glue.

A verdict or word that differs between runs is recorded with its values (the chapter then
prints "sensitive: both X and Y occur ..."); a table or phrase (Markdown) that differs is
reported, and the study exits 1: its producer must print fewer digits or say what is robust.

    python dev/digits_study.py                    # all notebooks, 8 seeds, both environments
    python dev/digits_study.py --notebooks book/06_example2.ipynb --seeds 4
    python dev/digits_study.py --report-only      # aggregate the records of the last run again

Expensive: (1 + seeds) x 2 executions of every notebook, two at a time.  It is not part of CI;
CI checks the rule with fresh perturbations (tests/book/test_portable_digits.py).
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import glob
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: The second floating-point environment (see docs/guarantees.md, "What is reproducible, and where").
SECOND_ENV = {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX", "NPY_DISABLE_CPU_FEATURES": "X86_V3"}
#: On a CPU with AVX-512, numpy's AVX-512 kernels switched off: its AVX2 kernels, as on a CPU
#: without AVX-512 (on one without, the same as the default environment).
NO_AVX512_ENV = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}
ENVS = {"default": {}, "second": SECOND_ENV, "no-avx512": NO_AVX512_ENV}
OUT = ROOT / "ssmc" / "book" / "digits.json"
#: What a pass perturbs (``study.passes``): since pass 7, the problem's parameters too.
PERTURBS = "initial states, optimiser starts and the problem's parameters (ssmc.digits)"


def execute(notebooks, record, seed, env_name, log):
    """Execute ``notebooks`` in one fresh kernel each, recording glued values to ``record``."""
    import nbformat
    from nbclient import NotebookClient

    for nbpath in notebooks:
        nb = nbformat.read(nbpath, as_version=4)
        t0 = time.time()
        client = NotebookClient(nb, timeout=3600, kernel_name="python3",
                                resources={"metadata": {"path": str(Path(nbpath).parent)}})
        client.execute()
        # every text a cell shows (printed or displayed), to find displays that vary between runs,
        # and a hash of every glued figure, to find figures that vary (images_that_vary)
        texts, images = {}, {}
        for i, cell in enumerate(nb.cells):
            for j, o in enumerate(cell.get("outputs", [])):
                book = o.get("metadata", {}).get("scrapbook")
                if book:
                    png = o.get("data", {}).get(book.get("mime_prefix", "") + "image/png")
                    if png:
                        images[f"{Path(nbpath).name}:{book.get('name')}"] = _hash("".join(png))
                    continue   # glued values are recorded by the glue itself
                t = o.get("text") if o.get("output_type") == "stream" else \
                    (o.get("data", {}).get("text/markdown") or o.get("data", {}).get("text/plain"))
                if t:
                    texts[f"{Path(nbpath).name}#cell{i}.{j}"] = t if isinstance(t, str) else "".join(t)
        texts = _by_cell(texts)
        with open(Path(record).with_suffix(".texts.jsonl"), "a", encoding="utf-8") as fh:
            for k, t in texts.items():
                fh.write(json.dumps({"key": k, "value": t}) + "\n")
        with open(_images_file(record), "a", encoding="utf-8") as fh:
            for k, h in images.items():
                fh.write(json.dumps({"key": k, "value": h}) + "\n")
        if seed == "base":  # kept, to compare the two environments' outputs (dev/compare_outputs.py)
            out = Path(record).parent / f"executed-{env_name}"
            out.mkdir(exist_ok=True)
            nbformat.write(nb, str(out / Path(nbpath).name))
        print(f"{env_name} seed={seed} {Path(nbpath).name}: {time.time() - t0:.0f} s", file=log, flush=True)


def run_config(env_name, seed, notebooks, workdir):
    """One configuration in its own process (its environment must be set before Python starts)."""
    record = workdir / f"rec-{env_name}-{'base' if seed is None else seed}.jsonl"
    record.unlink(missing_ok=True)
    record.with_suffix(".texts.jsonl").unlink(missing_ok=True)
    _images_file(record).unlink(missing_ok=True)
    env = dict(os.environ)
    env.pop("SSMC_PERTURB_SEED", None)
    env.update(ENVS[env_name])
    env["SSMC_DIGITS_RECORD"] = str(record)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    if seed is not None:
        env["SSMC_PERTURB_SEED"] = str(seed)
    cmd = [sys.executable, __file__, "--execute", "--env", env_name, "--seed", "base" if seed is None else str(seed),
           "--notebooks", *notebooks]
    with open(workdir / "log.txt", "a") as log:
        rc = subprocess.call(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    return env_name, seed, rc, record


def seeds_per_environment(per_notebook):
    """The fewest perturbed runs any notebook has in either environment of the rule (default
    and second), over every pass: what the rule's "at least 8 in both environments" is checked
    on."""
    return min(len(runs.get(e, ())) for runs in per_notebook.values() for e in ("default", "second"))


def _config_of(path):
    """``(environment, seed)`` of a record file ``rec-<environment>-<seed or base>[.texts].jsonl``
    (an environment's name may hold hyphens: ``no-avx512``)."""
    env, _, seed = path.name.split(".")[0][len("rec-"):].rpartition("-")
    return env, None if seed == "base" else int(seed)


def _images_file(record):
    """The figure hashes of a configuration: ``img-<env>-<seed>.jsonl`` beside its record."""
    record = Path(record)
    return record.parent / ("img-" + record.name[len("rec-"):])


def _hash(text):
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def _number_fields(base, sp, integer):
    """The fields of a number's entry: its range, its runs, its digits and its text by the rule."""
    from ssmc import digits

    return {"lo": sp.lo, "hi": sp.hi, "runs": sp.runs, "text": digits.shown(base, sp, integer=integer),
            "digits": digits.portable_digits(sp) if not (integer and sp.lo == sp.hi) else None}


def _text_fields(distinct):
    """The fields of a verdict's or word's entry: the texts seen and the one printed."""
    from ssmc import digits

    return {"values": distinct, "text": distinct[0] if len(distinct) == 1 else digits.sensitive_text(distinct)}


def aggregate(records):
    """``{key: entry}`` from the record files, and the list of unstable Markdown keys."""
    from ssmc import digits

    values = {}
    kinds = {}
    for cfg, path in records:
        if not path.exists():
            continue
        for line in path.read_text(encoding="utf-8").splitlines():
            r = json.loads(line)
            values.setdefault(r["key"], []).append((cfg, r["value"]))
            kinds.setdefault(r["key"], set()).add(r["kind"])
    entries, unstable = {}, []
    for key in sorted(values):
        vals = values[key]
        ks = set(kinds[key])
        if "markdown" in ks and all(str(v).lstrip().startswith(("|", "```{table}")) for _, v in vals):
            ks = (ks - {"markdown"}) | {"table"}   # a table (recorded before tables had their own kind)
        if ks & {"int", "float"} and ks <= {"int", "float", "other"} and "other" in ks:
            # a number in some runs, None in others (an entry time of a run that may not enter):
            # its digits from the runs that have it
            vals = [(cfg, v) for cfg, v in vals if v is not None]
            ks = ks - {"other"}
        kind = (sorted(ks)[0] if len(ks) == 1 else "float" if ks <= {"int", "float"} else
                "table" if "table" in ks else "mixed")
        base = next((v for cfg, v in vals if cfg == ("default", None)), vals[0][1] if vals else None)
        if kind in ("float", "int"):
            nums = [float(v) if not isinstance(v, str) else float(v) for _, v in vals]
            sp = digits.spread_of(nums)
            if sp is None:  # a non-finite value somewhere
                texts = sorted({repr(v) for v in nums})
                entries[key] = {"kind": kind, "lo": None, "hi": None, "runs": len(nums),
                                "text": digits.format_sig(float(base), digits.MAX_DIGITS) if len(texts) == 1
                                else "sensitive: undefined in some runs under 1e-12 perturbations", "values": texts}
                continue
            entries[key] = {"kind": kind, "base": float(base), **_number_fields(float(base), sp, kind == "int")}
        elif kind == "text":
            distinct = sorted({str(v) for _, v in vals})
            entries[key] = {"kind": "text", "runs": len(vals), **_text_fields(distinct)}
        elif kind in ("table", "table-display"):
            entries[key] = {"kind": kind, "runs": len(vals)}      # judged by its cells
        elif kind == "markdown":
            hashes = sorted({_hash(v) for _, v in vals})
            entries[key] = {"kind": "markdown", "variants": len(hashes), "runs": len(vals),
                            "sha256": _hash(base)}
            short = all(len(v) <= 300 and "\n" not in v for _, v in vals)
            if len(hashes) > 1 and short:
                # a phrase (a verdict in words): the chapter prints it as sensitive
                entries[key]["values"] = sorted({v for _, v in vals})
            elif len(hashes) > 1:
                variants = {}
                for cfg, v in vals:
                    variants.setdefault(_hash(v), (cfg, v))
                unstable.append((key, list(variants.values())))
        elif kind == "cells":
            import numpy as np

            sizes = {len(v) for _, v in vals}
            if len(sizes) != 1:
                raise SystemExit(f"digits_study: {key}: maps of different sizes {sorted(sizes)} between runs")
            A = np.array([v for _, v in vals])
            base_run = next((v for cfg, v in vals if cfg == ("default", None)), None)
            sens = np.flatnonzero(np.any(A != A[0], axis=0))
            entries[key] = {"kind": "cells", "cells": int(A.shape[1]), "runs": len(vals),
                            "sensitive": sens.tolist(),
                            "verdicts": {str(int(i)): sorted({int(x) for x in A[:, i]}) for i in sens},
                            # the unperturbed run's verdict of each sensitive cell: where it is
                            # counted.  Only an unperturbed run says it (a study of more seeds
                            # without one, --no-base, leaves a cell it finds sensitive without a
                            # base: the unperturbed chapter then counts the cell by its own verdict)
                            "base": {} if base_run is None else {str(int(i)): int(base_run[i]) for i in sens}}
            if base_run is not None:   # every cell's unperturbed verdict, for cells sensitive in an earlier pass
                entries[key]["_base_all"] = [int(x) for x in base_run]
        else:
            entries[key] = {"kind": kind, "runs": len(vals)}
    return entries, unstable


def _by_cell(texts):
    """``{notebook#cellI: text}``: the texts of each cell's outputs joined in order.  A stream
    printed by one cell may arrive in one output or in several (the kernel flushes when it
    likes), so outputs are judged by cell, not one by one."""
    import re

    def split(key):        # "nb.ipynb#cell3.1" -> ("nb.ipynb#cell3", 1); a cell's key is its own
        m = re.fullmatch(r"(.*#cell\d+)\.(\d+)", key)
        return (m.group(1), int(m.group(2))) if m else (key, 0)
    cells = {}
    for key in sorted(texts, key=split):
        cell = split(key)[0]
        cells[cell] = cells.get(cell, "") + texts[key]
    return cells


def unstable_texts(workdir):
    """The printed or displayed outputs (not glued) that differ between the runs; a displayed
    :class:`ssmc.book.Table` is judged by its cells, not here."""
    tables = set()
    for path in sorted(workdir.glob("rec-*.jsonl")):
        if path.name.endswith(".texts.jsonl"):
            continue
        for line in path.read_text(encoding="utf-8").splitlines():
            r = json.loads(line)
            if r["kind"] == "table-display":
                tables.add(r["value"])
    seen = {}
    for path in sorted(workdir.glob("rec-*.texts.jsonl")):
        cfg = _config_of(path)
        runs = [{}]       # the records of one execution of the notebooks (a key repeats in the next)
        for line in path.read_text(encoding="utf-8").splitlines():
            r = json.loads(line)
            if r["key"] in runs[-1]:
                runs.append({})
            runs[-1][r["key"]] = r["value"]
        for run in runs:
            for key, value in _by_cell(run).items():
                if _hash(value) in tables or value.lstrip().startswith("| "):
                    continue   # a displayed table: its cells are judged one by one
                seen.setdefault(key, {}).setdefault(_hash(value), (cfg, value))
    return [(k, list(v.values())) for k, v in sorted(seen.items()) if len(v) > 1]


def images_that_vary(workdir):
    """``{notebook:glue name: number of distinct images}`` of the glued figures whose PNG is not
    the same in every run of the work directory (any seed, any environment): figures that
    follow the last bits.  Each must be drawn from what holds, or be one of the figures the
    portable nbval does not compare byte for byte (``tests/nbval_strict.PORTABLE_IMAGE_EXCLUSIONS``)."""
    seen = {}
    for path in sorted(Path(workdir).glob("img-*.jsonl")):
        for line in path.read_text(encoding="utf-8").splitlines():
            r = json.loads(line)
            seen.setdefault(r["key"], set()).add(r["value"])
    return {k: len(v) for k, v in sorted(seen.items()) if len(v) > 1}


def first_difference(a, b):
    la, lb = a.splitlines(), b.splitlines()
    for x, y in zip(la, lb):
        if x != y:
            return x, y
    return (la[len(lb)] if len(la) > len(lb) else "", lb[len(la)] if len(lb) > len(la) else "")


def accumulate(prev, e, has_base=True):
    """An entry of this study merged with the committed one of an earlier study of the same key:
    the ranges and the texts seen add up (more seeds only widen what the rule sees), and the
    text is chosen again from the union.  ``--replace`` skips this (after a change of what a
    chapter computes, the earlier runs no longer count)."""
    from ssmc import digits

    kind = e.get("kind")
    if kind != prev.get("kind"):
        return e
    if kind in ("float", "int") and (e.get("lo") is None or prev.get("lo") is None):
        # undefined (non-finite) in some run of either study: it stays so with more seeds
        seen = set()
        for x in (e, prev):
            seen |= set(x.get("values", ())) if x.get("lo") is None else {repr(float(x["lo"])), repr(float(x["hi"]))}
        if len(seen) == 1:
            return e
        out = {k: v for k, v in e.items() if k not in ("digits", "lo", "hi", "text", "values")}
        return dict(out, lo=None, hi=None, runs=e["runs"] + prev["runs"], values=sorted(seen),
                    text="sensitive: undefined in some runs under 1e-12 perturbations")
    if kind in ("float", "int"):
        sp = digits.Spread(min(e["lo"], prev["lo"]), max(e["hi"], prev["hi"]), e["runs"] + prev["runs"])
        # the unperturbed value: this study's if it ran one, else the committed entry's
        base = e["base"] if has_base or prev.get("base") is None else prev["base"]
        return dict(e, **_number_fields(base, sp, kind == "int"))
    if kind == "text":
        distinct = sorted(set(e["values"]) | set(prev.get("values", ())))
        return dict(e, runs=e["runs"] + prev["runs"], **_text_fields(distinct))
    if kind == "markdown" and ("values" in e or "values" in prev):
        vals = sorted(set(e.get("values", ())) | set(prev.get("values", ())))
        return dict(e, values=vals, runs=e["runs"] + prev["runs"]) if len(vals) > 1 else e
    return e


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--notebooks", nargs="*", default=None, help="default: book/*.ipynb")
    p.add_argument("--seeds", type=int, default=8, help="perturbed runs per environment (default 8)")
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--envs", nargs="*", default=["default", "second"], choices=list(ENVS))
    p.add_argument("--workdir", default=str(ROOT / "_build" / "digits-study"))
    p.add_argument("--report-only", action="store_true")
    p.add_argument("--no-base", action="store_true", help="run only the perturbed seeds (more seeds for a "
                   "work directory that has the unperturbed runs already)")
    p.add_argument("--replace", action="store_true", help="replace the committed entries of the keys this "
                   "study sees instead of adding its runs to theirs (after a chapter's computation changed)")
    p.add_argument("--execute", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--env", help=argparse.SUPPRESS)
    p.add_argument("--seed", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    notebooks = a.notebooks or sorted(glob.glob(str(ROOT / "book" / "*.ipynb")))
    if a.execute:
        execute(notebooks, os.environ["SSMC_DIGITS_RECORD"], a.seed, a.env, sys.stdout)
        return 0
    if a.seeds < 1 or a.jobs < 1:
        print("digits_study: --seeds and --jobs must be at least 1", file=sys.stderr)
        return 2
    workdir = Path(a.workdir).resolve()
    workdir.mkdir(parents=True, exist_ok=True)
    configs = [(e, s) for e in a.envs
               for s in ([] if a.no_base else [None]) + list(range(a.first_seed, a.first_seed + a.seeds))]
    records = [((e, s), workdir / f"rec-{e}-{'base' if s is None else s}.jsonl") for e, s in configs]
    t0 = time.time()
    if not a.report_only:
        (workdir / "log.txt").unlink(missing_ok=True)
        failed = []
        with cf.ThreadPoolExecutor(a.jobs) as pool:
            for env_name, seed, rc, _ in pool.map(lambda c: run_config(c[0], c[1], notebooks, workdir), configs):
                print(f"  {env_name:7s} seed {seed}: {'ok' if rc == 0 else f'FAILED (exit {rc})'}", flush=True)
                if rc:
                    failed.append((env_name, seed))
        if failed:
            print(f"digits_study: {len(failed)} configuration(s) failed; see {workdir / 'log.txt'}", file=sys.stderr)
            return 1
    # every record file of the work directory: seeds added by a later call (--first-seed) count too
    records = [(_config_of(p), p) for p in sorted(workdir.glob("rec-*.jsonl")) if not p.name.endswith(".texts.jsonl")]
    from ssmc import digits as digits_mod

    entries, unstable = aggregate(records)
    unstable += unstable_texts(workdir)
    old = json.loads(OUT.read_text(encoding="utf-8"))["keys"] if OUT.exists() else {}
    merged = dict(old)
    for key, e in entries.items():
        prev = old.get(key)
        if not a.replace and prev:
            e = accumulate(prev, e, has_base=any(cfg == ("default", None) for cfg, _ in records))
        if e.get("kind") == "cells" and prev and prev.get("kind") == "cells" and prev["cells"] == e["cells"]:
            # a map's sensitive cells accumulate over studies (a later pass with other seeds only adds)
            sens = sorted(set(prev["sensitive"]) | set(e["sensitive"]))
            base = {**e.get("base", {}), **prev.get("base", {})}
            if a.replace and e.get("_base_all") is not None:
                # the code changed: every reference verdict is this pass's unperturbed one (the
                # cells found sensitive before stay so, by their new verdicts)
                base = {str(i): e["_base_all"][i] for i in sens}
            # a cell an earlier pass found sensitive without an unperturbed run (--no-base) takes
            # this pass's unperturbed verdict, so every sensitive cell has its reference verdict
            base_all = e.get("_base_all")
            if base_all is not None:
                base = {**{str(i): base_all[i] for i in sens}, **base}
            e = dict(e, sensitive=sens, runs=prev["runs"] + e["runs"],
                     verdicts={**prev.get("verdicts", {}), **e.get("verdicts", {})}, base=base)
        e.pop("_base_all", None)
        merged[key] = e
        entries[key] = e
    meta = {"rule": "ssmc.digits.shown: REL 1e-12, widened by 10x the range and by REL|v|, at most "
                    "MAX_DIGITS significant digits",
            "environments": {k: v for k, v in ENVS.items() if k in {c[0] for c, _ in records}},
            "seeds": sorted({c[1] for c, _ in records if c[1] is not None}),
            "notebooks": [Path(n).name for n in notebooks],
            "minutes": round((time.time() - t0) / 60, 1)}
    varying = images_that_vary(workdir)
    # per notebook: every seed and environment it ran in, over all the studies that ran it
    runs_here = {Path(n).name: {e: sorted({c[1] for c, _ in records if c[0] == e and c[1] is not None})
                                for e in {c[0] for c, _ in records}} for n in notebooks}
    prev_runs = (json.loads(OUT.read_text(encoding="utf-8")).get("study", {}).get("per_notebook", {})
                 if OUT.exists() else {})
    per_nb = dict(prev_runs)
    for nb, envs in runs_here.items():
        if a.replace:          # the replaced notebooks' entries are this study's alone
            per_nb.pop(nb, None)
        per_nb[nb] = {e: sorted(set(per_nb.get(nb, {}).get(e, [])) | set(seeds))
                      for e in set(envs) | set(per_nb.get(nb, {}))
                      for seeds in [envs.get(e, [])]}
    meta["per_notebook"] = per_nb
    meta["seeds_per_environment"] = seeds_per_environment(per_nb)
    # which CPU and numpy kernels each pass ran on: "default" is a different environment on each
    prev_passes = (json.loads(OUT.read_text(encoding="utf-8")).get("study", {}).get("passes", [])
                   if OUT.exists() else [])
    from ssmc.memo import describe_machine

    this_pass = {"cpu": describe_machine(), "envs": sorted({c[0] for c, _ in records}),
                 "perturbs": PERTURBS,
                 "seeds": meta["seeds"], "notebooks": meta["notebooks"],
                 **({"replaced_earlier_passes": True} if a.replace else {})}
    meta["passes"] = prev_passes + ([this_pass] if this_pass not in prev_passes else [])
    prev_images = (json.loads(OUT.read_text(encoding="utf-8")).get("study", {}).get("images_that_vary", {})
                   if OUT.exists() else {})
    if a.replace:     # the replaced notebooks' figures are judged by this study alone
        prev_images = {k: v for k, v in prev_images.items() if k.split(":", 1)[0] not in meta["notebooks"]}
    meta["images_that_vary"] = {**prev_images, **{k: max(v, prev_images.get(k, 0)) for k, v in varying.items()}}
    if OUT.exists():   # a study of some notebooks adds to the record of the others
        prev = json.loads(OUT.read_text(encoding="utf-8")).get("study", {})
        if prev.get("notebooks"):
            meta["notebooks"] = sorted(set(prev["notebooks"]) | set(meta["notebooks"]))
            meta["environments"] = {**prev.get("environments", {}), **meta["environments"]}
            meta["seeds"] = sorted(set(prev.get("seeds", [])) | set(meta["seeds"]))
            meta["minutes"] = round(prev.get("minutes", 0) + meta["minutes"], 1)
    OUT.write_text(json.dumps({"study": meta, "keys": merged}, indent=1, sort_keys=True, ensure_ascii=False) + "\n",
                   encoding="utf-8")
    changed = [k for k in entries if k in old and old[k].get("text") != entries[k].get("text")]
    sens = [k for k, e in entries.items() if e.get("kind") in ("text", "markdown") and len(e.get("values", ())) > 1]
    ranges = [k for k, e in entries.items() if str(e.get("text", "")).startswith("between")]
    print(f"digits_study: {len(entries)} keys from {len(records)} runs; {len(changed)} texts changed; "
          f"{len(sens)} sensitive verdicts; {len(ranges)} printed as ranges; {len(unstable)} unstable tables")
    for k in changed:
        print(f"  changed {k}: {old[k].get('text')!r} -> {entries[k].get('text')!r}")
    for k in sens + ranges:
        print(f"  {k}: {entries[k].get('text') or digits_mod.sensitive_text(entries[k]['values'])}")
    for key, n in varying.items():
        print(f"  figure {key}: {n} different images under 1e-12 perturbations")
    for key, variants in unstable:
        (c1, v1), (c2, v2) = variants[0], variants[1]
        x, y = first_difference(v1, v2)
        print(f"  UNSTABLE {key}: {len(variants)} variants; {c1}: {x[:160]!r}\n{'':{len(key) + 13}}{c2}: {y[:160]!r}")
    return 1 if unstable else 0


if __name__ == "__main__":
    sys.exit(main())
