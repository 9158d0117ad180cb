"""Command line: ``python -m ssmc {check, simulate, figures, map}``.

Argument handling only; the work is in the package.  Bad input exits with status 2 and one
line naming what is wrong (never a traceback).
"""
from __future__ import annotations

import argparse
import contextlib
import math
import re
import sys
import time
import warnings

from .cli_common import add_filter_options, dumps, filter_kwargs, parse_bytes
from .errors import SSMCError


#: What argparse takes for a (negative) number after an option, not for an option: -1, -.5,
#: -1e-4, -inf, -nan (its default knows only -1 and -.5, so "--dt -1e-4" missed the validator).
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*([eE][-+]?\d+)?|\.\d+([eE][-+]?\d+)?|inf|infinity|nan)$", re.I)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message):  # one line, status 2
        self.exit(2, f"ssmc: error: {message}\n")


def _fmt(v):
    from .tables import format_value

    return format_value(v, 6, missing="-")


def cmd_check(args):
    from . import paper, paper_row

    if args.certify:
        return _cmd_certify(args)
    for option, value in (("--example", args.example), ("--budget", args.budget)):
        if value is not None:
            raise SSMCError(f"{option}: an option of check --certify; add --certify or drop it")
    rows = paper.check_rows()
    if args.json:
        print(dumps([r.as_dict() for r in rows], indent=1, default=paper.jsonable))
        return 0
    wid = max(len(r.id) for r in rows)
    wwh = min(28, max(len(r.where) for r in rows))
    wk = max(len(k) for k in paper_row.KINDS)
    wv = max(len(w) for pair in paper_row.VERDICT_WORDS.values() for w in pair)
    print(f"{'id':<{wid}}  {'where':<{wwh}}  {'kind':<{wk}}  {'paper':>14}  {'computed':>14}  {'verdict':<{wv}}  note")
    for r in rows:
        # the paper's value as it prints it (487.5263, π/2); the verdict in the row's own words
        # (a reconstruction "reproduces", a value the paper never prints "passes")
        word = paper_row.verdict(r)
        print(f"{r.id:<{wid}}  {r.where[:wwh]:<{wwh}}  {r.kind:<{wk}}  {paper_row.paper_shown(r, 6, missing='-'):>14}  "
              f"{_fmt(r.computed):>14}  {word if r.agrees else word.upper():<{wv}}  {r.note}")
    counts = paper.counts_by_kind(rows)
    parts = [f"{k} {c['rows']} ({c['agree']} agree, {c['disagree']} disagree)" for k, c in counts.items()]
    print(f"\n{len(rows)} rows: " + "; ".join(parts))
    return 0


def _cmd_certify(args):
    """``check --certify``: the design table of one example with the certifier's verdicts, and a
    closing note of what it proves, refutes and leaves undecided."""
    from . import certify, examples
    from .checks import certify_rows, check_design

    name = args.example or "example2"
    if name not in examples.NAMES:
        raise SSMCError(f"--example: expected one of {', '.join(examples.NAMES)}, got {name!r}")
    budget = certify.check_budget("--budget", certify.DEFAULT_SECONDS if args.budget is None else args.budget)
    # --budget is the command's: the certifier gets what building the example and the sampled
    # table leave of it (8/10 of that, less a second)
    t0 = time.monotonic()
    ex = examples.get(name)
    rows = check_design(ex.manifold, horizon=ex.horizon)
    left = budget - (time.monotonic() - t0)
    if left <= 0.05 * budget:
        raise SSMCError(f"--budget: {budget:g} s is used up by the sampled table ({budget - left:.3g} s) before the "
                        "certifier starts; give a larger budget")
    # whole seconds (a later run reads the same certificates), with a margin for the statements'
    # symbolic steps and the printing
    seconds = max(1.0, math.floor(0.8 * left) - 1)
    rows = certify_rows(rows, ex.manifold, seconds)
    if args.json:
        print(dumps([r.as_dict() for r in rows], indent=1))
        return 0
    print(rows)
    words = {}
    for r in rows:
        first = (r.how or "").split(" ", 1)[0]
        if first in ("proved", "refuted", "undecided"):
            words.setdefault(first, []).append(r.name.split(":")[0])
    print(f"\n{name}, certified by interval arithmetic (codac) in {seconds:g} s of the {budget:g} s budget: "
          + "; ".join(f"{w} {len(words.get(w, []))} ({', '.join(words.get(w, [])) or '-'})"
                      for w in ("proved", "refuted", "undecided"))
          + ". The other rows are sampled, optimised or at a point; a thin wall crossed between two Euler steps "
            "(a run) and Delta_g outside X (an unbounded set) are not certified.")
    return 0


#: Recording of ``simulate`` for the robust and plain-SMC controllers (see cmd_simulate).
CLI_RECORD_EVERY = 200


def _finite(name, v):
    if v is not None and not math.isfinite(v):
        raise SSMCError(f"{name}: must be finite, got {v}")


def _simulate_checks(args, ex):
    """Refuse what ``simulate``'s arguments get wrong; the options that give ``phi`` by hand."""
    n = ex.system.n
    if len(args.x0) != n:
        raise SSMCError(f"--x0: {args.example} has {n} states, got {len(args.x0)} numbers")
    for name in ("alpha", "beta", "tf", "horizon", "dt"):
        _finite("--" + name, getattr(args, name))
    for i, v in enumerate(args.x0):
        if not math.isfinite(v):
            raise SSMCError(f"--x0: every entry must be finite, got {args.x0}")
    given = [a for a in ("alpha", "beta", "tf") if getattr(args, a) is not None]
    if given and ex.system.m != 1:
        raise SSMCError(f"--{given[0]}: the alpha/beta family is for example2 (one input); example3 uses sigma(0) cos t")
    if given and args.controller != "robust":
        raise SSMCError(f"--{given[0]}: phi is used by the robust controller only")
    if args.phi_auto and args.controller != "robust":
        raise SSMCError("--phi-auto: phi is used by the robust controller only")
    if args.phi_auto and given:
        raise SSMCError(f"--phi-auto: chooses phi itself; drop --{given[0]} (or drop --phi-auto to give phi by hand)")
    return given


def _simulate_transient(args, ex, x0, given):
    """The robust controller's ``phi``: designed, given by hand or the example's; ``None`` for
    the other controllers."""
    from .transient import TrigTransient

    phi = None
    if args.controller == "robust":
        if args.phi_auto:
            from .design import auto_transient

            phi = auto_transient(ex, x0).phi
        elif given:
            if args.alpha is None:
                raise SSMCError("--alpha: required with --beta/--tf")
            phi = TrigTransient.paper_family(args.alpha, 0.0 if args.beta is None else args.beta, tf=args.tf)
        else:
            phi = ex.default_transient(x0)
    return phi


def _print_summary(args, s, ctrl, x0, horizon):
    """``simulate``'s summary as text."""
    from .trajectory import BOUND_TOL

    print(f"{args.example}  controller={s.controller}  x0={_fmt(list(x0))}  horizon={horizon:g} s  dt={s.dt:g}")
    if s.tf is not None:
        print(f"  phi: {ctrl.phi!r}")
    print(f"  verdict: {s.verdict}")
    print(f"  reason:  {s.reason}")
    rows = [("entered unsafe set D", s.entered_unsafe), ("first time in D [s]", s.first_unsafe_time),
            ("min barrier margin (signed distance to dD)", s.min_barrier_margin),
            ("  taken over", f"{s.margin_over} of the Euler polygon"),
            ("  attained at t [s]", s.min_barrier_margin_time), ("reaching time of sigma to phi [s]", s.reach_time),
            ("final ||x||", s.final_norm), ("convergence radius", s.convergence_radius), ("max |u|", s.max_abs_u),
            ("Euler steps", s.steps), ("loop stopped", s.status)]
    for k, v in rows:
        print(f"  {k:<44} {_fmt(v)}")
    for note in s.notes:
        print(f"  note: {note}")
    for name, b in s.bounds.items():
        if b["excess"] > BOUND_TOL:
            print(f"  bound {name} exceeded by up to {_fmt(b['excess'])} at t = {_fmt(b['t'])} s")
    hyp = s.hypotheses
    if s.safety_filter is not None:
        f = s.safety_filter
        print(f"  filter: active at {f['active_steps']} steps; parameters {dumps(f['parameters'])}")
        print("  the paper's hypotheses: not applicable (a safety filter, not safe SMC); the filter's assumptions:")
        for h in hyp[1:]:
            print(f"    {h['name']}: {'holds' if h['holds'] is True else h['holds'] if h['holds'] else 'FAILS'}"
                  f" -- {h['evidence']}")
        from .filters import guarantee

        print(f"  what it guarantees: {guarantee(f['name'].split('+')[0])}")
    elif hyp:
        print("  hypotheses of the paper that fail for this design and start:")
        for h in hyp:
            print(f"    {h['name']}: {h['statement']} -- {h['evidence']}")
    else:
        print("  every hypothesis of the paper checked here holds (P.1-P.3, Assumptions 1-2, g0 non-singular)")


def cmd_simulate(args):
    """``python -m ssmc simulate``: one run of an example, its summary as text or JSON."""
    from . import examples
    from .simulation import simulate

    ex = examples.get(args.example)
    given = _simulate_checks(args, ex)
    x0 = tuple(args.x0)
    fkw = filter_kwargs(args)
    phi = _simulate_transient(args, ex, x0, given)
    ctrl = ex.controller(args.controller, phi, **fkw)
    horizon = ex.horizon if args.horizon is None else args.horizon
    max_memory = parse_bytes(args.max_memory)
    # the command line prints the summary, not the time series: it records only what the summary
    # reads (the margin is taken over every segment regardless); the item-4 reading along a nominal run
    # needs every step
    rec = 1 if args.controller == "nominal" else CLI_RECORD_EVERY
    tr = simulate(ex.manifold, ctrl, x0, horizon, dt=args.dt, disturbance=not args.no_disturbance,
                  record_every=rec, max_memory=max_memory)
    s = tr.summary
    if args.json:
        print(dumps(s.cli_dict()))
        return 0
    _print_summary(args, s, ctrl, x0, horizon)
    return 0


def cmd_figures(args):
    from . import figures

    import os

    out = os.path.abspath(args.out)
    # before any computation, and without creating anything: the directory (or its nearest
    # existing parent) must be a writable directory
    probe = out
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise SSMCError(f"--out: cannot write figures into {args.out} ({probe} is not a directory)")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise SSMCError(f"--out: cannot write figures into {args.out} ({probe} is not writable)")
    formats = [f.strip() for f in args.format.split(",") if f.strip()]
    figures.write_figures(args.out, formats=formats, horizon_scale=args.horizon_scale, progress=not args.no_progress)
    return 0


def build_parser():
    p = _Parser(prog="python -m ssmc", description="Safe sliding mode control: the paper's numbers, runs and figures.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    c = sub.add_parser("check", help="every number the paper states, recomputed")
    c.add_argument("--json", action="store_true", help="print a JSON list of rows")
    c.add_argument("--certify", action="store_true",
                   help="the design table of one example, proved, refuted or undecided by interval arithmetic")
    c.add_argument("--example", help="with --certify: example2 (default) or example3")
    c.add_argument("--budget", type=float, metavar="SECONDS", help="with --certify: the time budget (default 60)")
    c.set_defaults(func=cmd_check)
    s = sub.add_parser("simulate", help="one closed-loop run and its safety summary")
    s.add_argument("example", help="example2 or example3")
    s.add_argument("--x0", type=float, nargs="+", required=True, metavar="X", help="initial state")
    s.add_argument("--controller", default="robust",
                   help="nominal, robust or smc (the paper's laws), or a safety filter: cbf-qp, robust-cbf, issf, tissf")
    s.add_argument("--alpha", type=float, help="phi = alpha + alpha cos t + beta sin t (example2)")
    s.add_argument("--beta", type=float)
    s.add_argument("--tf", type=float, help="end of the reaching phase (default: the exact first zero of phi)")
    s.add_argument("--phi-auto", action="store_true",
                   help="choose phi automatically: safe and converged at dt and dt/2 (refused from inside F or D0)")
    s.add_argument("--horizon", type=float, help="final time in seconds")
    s.add_argument("--dt", type=float, default=1e-4, help="Euler step (default 1e-4, the paper's)")
    s.add_argument("--no-disturbance", action="store_true", help="simulate the nominal plant")
    s.add_argument("--max-memory", default="2GiB", metavar="SIZE",
                   help="memory budget of the time series (default 2GiB); a longer run records every k-th step")
    s.add_argument("--json", action="store_true")
    add_filter_options(s)
    s.set_defaults(func=cmd_simulate)
    f = sub.add_parser("figures", help="write fig1..fig7 from the book's code")
    f.add_argument("--out", required=True, help="output directory")
    f.add_argument("--format", default="png", help="comma-separated: png,pdf,svg")
    f.add_argument("--horizon-scale", type=float, default=1.0, help="shorten every simulation (tests)")
    f.add_argument("--no-progress", action="store_true")
    f.set_defaults(func=cmd_figures)
    from . import cli_map

    cli_map.add_parser(sub)
    return p


class Terminated(KeyboardInterrupt):
    """Raised in the main thread by SIGTERM (or SIGHUP) while :func:`main` runs.  A ``KeyboardInterrupt``,
    so every clean-up that SIGINT triggers (``with`` blocks closing a local cluster, partial
    files removed by :func:`ssmc.files.write_atomic`, Dask futures cancelled) runs for it too."""


#: Exit status of an interrupted command: 128 + the signal's number, as a shell reports it.
INTERRUPT_STATUS = {"SIGINT": 130, "SIGTERM": 143, "SIGHUP": 129}


@contextlib.contextmanager
def _signal_policy():
    """SIGINT and SIGTERM raise (``KeyboardInterrupt``, :class:`Terminated`) once; a second signal
    during the clean-up that follows is ignored, so the clean-up finishes.  The previous
    handlers are restored on exit (``main`` may be called in-process)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    names = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}
    if hasattr(signal, "SIGHUP"):        # the terminal or the ssh session closed (not on Windows)
        names[signal.SIGHUP] = "SIGHUP"
    old = {s: signal.getsignal(s) for s in names}

    def ignore(signum, frame):
        pass

    def handler(signum, frame):
        for s in names:
            signal.signal(s, ignore)
        raise (KeyboardInterrupt if signum == signal.SIGINT else Terminated)(names[signum])
    for s in list(names):
        if signal.getsignal(s) is signal.SIG_IGN:   # ignored by who started us (nohup): keep it so
            del names[s]
    for s in names:
        signal.signal(s, handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _say(line):
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError, AttributeError):   # no stderr left to say it on
        pass


def main(argv=None):
    """Run the command line; returns the exit status.

    0 on success; 2 with one line ``ssmc: error: ...`` for bad input or an environment that
    refused (a file to write, a cluster, memory); 130 / 143 with one line after SIGINT / SIGTERM
    (partial files removed, a local cluster stopped); 1 with one line for an internal error
    (``SSMC_TRACEBACK=1`` shows its traceback).  Never a traceback otherwise.
    """
    if sys.stdout is None or sys.stdout.closed:
        _say("ssmc: error: standard output is closed, so the result would be lost; "
             "redirect it to a file or /dev/null instead of closing it")
        return 2
    with warnings.catch_warnings(), _signal_policy():
        try:
            return _run(argv)
        except KeyboardInterrupt as exc:
            return interrupted(exc)


def interrupted(exc):
    """The one line and the exit status of an interruption (``KeyboardInterrupt`` or :class:`Terminated`)."""
    name = (exc.args[0] if exc.args and exc.args[0] in INTERRUPT_STATUS else "SIGTERM") if isinstance(exc, Terminated) \
        else "SIGINT"
    _say(f"ssmc: interrupted ({name}); no partial file left behind")
    return INTERRUPT_STATUS[name]


def _run(argv):
    import os

    from .errors import SSMCWarning

    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "controller", None) is not None:
        from .control import CONTROLLERS

        if args.controller not in CONTROLLERS:
            parser.error(f"--controller: unknown controller {args.controller!r}; expected one of {', '.join(CONTROLLERS)}")
    if getattr(args, "example", None) is not None:
        from .examples import NAMES

        if args.example not in NAMES:
            parser.error(f"example: unknown example {args.example!r}; expected one of {', '.join(NAMES)}")

    def _show(message, category, filename, lineno, file=None, line=None):
        _say(f"warning: {message}")
    warnings.showwarning = _show
    # the package's warnings are part of the CLI's output: printed, also under -W error
    warnings.filterwarnings("default", category=SSMCWarning)
    try:
        status = args.func(args)
        sys.stdout.flush()
        return status
    except ValueError as exc:   # SSMCError and the validators'
        _say(f"ssmc: error: {exc}")
        return 2
    except BrokenPipeError:  # e.g. piped into `head` (an OSError too, so caught first)
        devnull = os.open(os.devnull, os.O_WRONLY)   # nothing left to flush at exit
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except MemoryError:
        _say("ssmc: error: out of memory; give a smaller --grid, --horizon or --max-memory")
        return 2
    except OSError as exc:   # the environment refused (a file to write, a directory to make): one line
        from .files import describe_os_error

        _say(f"ssmc: error: {describe_os_error(exc)}")
        return 2
    except Exception as exc:   # a bug: one line, and the way to see more
        if os.environ.get("SSMC_TRACEBACK"):
            raise
        text = str(exc).strip().splitlines()
        _say(f"ssmc: internal error: {type(exc).__name__}: {text[0] if text else ''} "
             "(SSMC_TRACEBACK=1 shows where; please report it)")
        return 1


if __name__ == "__main__":
    sys.exit(main())
