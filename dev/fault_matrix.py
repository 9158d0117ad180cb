#!/usr/bin/env python3
"""The fault matrix of issue 19: faults injected into ``python -m ssmc ...`` run as whole processes.

Every case starts the command line (or a small cluster of processes) in its own temporary
directory, injects one fault (a signal, a full or read-only filesystem, a silent or wrong Dask
scheduler, a lost worker, an absurd size, a closed stdout, ...), waits for it with a timeout and
judges the outcome.  A case survives only if every criterion holds:

* the process ends before the timeout (a timeout is a hang: the process group is killed);
* no ``Traceback`` on stderr, and the exit code the case expects;
* few stderr lines (progress lines ``ssmc: <stage>: chunk i/n done`` and the lines a clean run
  of the same command prints are not counted), at most 3 for a failing run, one of which
  starts with ``ssmc:``; exactly one where the issue asks for one line;
* every output file that exists is complete (PNG: signature and IEND chunk; SVG ends with
  ``</svg>\\n``; PDF ends with ``%%EOF``; JSON parses);
* no leftover temporary file (a name containing ``.tmp`` or starting with ``.`` that was not
  there before) in the output directory or in the cache directory the run used;
* no process of the run's session left alive after it ended (orphans);
* plus what the case itself expects (the message names the path, the JSON equals a clean
  run's, the old file is kept byte for byte, ...).

Usage (from the repository root)::

    .venv/bin/python dev/fault_matrix.py [--only SUBSTR] [--list] [--json FILE] [--timeout-scale F]

One line per case: ``PASS|FAIL|SKIP|INFO  <case id>  <seconds>  <why>``, then the tally
``N cases, M survived``.  Exit 0 iff every judged case passed (no FAIL, no SKIP).

Notes on the method:

* SIGINT / SIGTERM are sent to the whole process group, as a terminal's Ctrl-C does.  The exit
  status is accepted as 130 / 143 or as "killed by SIGINT / SIGTERM" (-2 / -15 to Python,
  which a shell also reports as 130 / 143) -- in both cases only with the "interrupted" line.
* The cases with absurd sizes run under RLIMIT_AS (half the machine's memory, at
  most its available memory less 2 GiB) so that a run that tries to allocate what the machine
  cannot hold fails in that run instead of waking the kernel's OOM killer for everyone.
* "No writable temporary directory" is made real with a private mount namespace
  (``unshare -m``) in which /tmp and /var/tmp are read-only and the working directory is /tmp:
  TMPDIR=/nonexistent-dir alone does not do it, Python's ``tempfile`` falls back to /tmp.
* Mounts (tmpfs) need root; cases that need one are SKIPped with the reason when mounting fails.
"""
from __future__ import annotations

import argparse
import errno
import json
import os
import re
import resource
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
PY = str(ROOT / ".venv" / "bin" / "python") if (ROOT / ".venv" / "bin" / "python").exists() else sys.executable
DASK = str(Path(PY).parent / "dask")
SSMC = [PY, "-m", "ssmc"]
USER_CACHE = Path(os.environ.get("SSMC_CACHE_DIR") or Path.home() / ".cache" / "ssmc")
DEFAULT_TIMEOUT = 120.0
VERBOSE = False                 # --verbose: every process's command, exit and stderr tail

X0 = ["--x0", "3.5", "1.5"]
SIM = ["simulate", "example2", *X0]                       # + --horizon ...
SIM_SHORT = [*SIM, "--horizon", "0.05"]
MAP_SMALL = ["map", "example2", "--controller", "nominal", "--grid", "3", "--horizon", "0.05", "--no-progress"]
PROGRESS = re.compile(r"^ssmc: [^:]+: chunk \d+/\d+ done$")


# ============================================================================ results and errors
class Skip(Exception):
    """The machine cannot run this case (the reason is printed)."""


class SetupError(Exception):
    """The case could not be set up (reported as FAIL "setup: ...")."""


@dataclass
class Run:
    """One finished process."""
    cmd: list
    rc: int | None
    out: bytes
    err: str
    secs: float
    timed_out: bool
    orphans: list = field(default_factory=list)
    peak_rss: int = 0             # bytes (VmHWM polled while it ran), with Proc(monitor=True)

    @property
    def text(self):
        return self.out.decode("utf-8", "replace")


def _short(s, n=150):
    s = " ".join(str(s).split())
    return s if len(s) <= n else s[: n - 3] + "..."


# ============================================================================ processes
def session_members(sid):
    """Live (non-zombie) processes of session ``sid``: [(pid, command line)]."""
    found = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
            rest = stat[stat.rindex(")") + 2:].split()
            if int(rest[3]) != sid or rest[0] == "Z":
                continue
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace").strip()
        except (OSError, ValueError, IndexError):
            continue
        found.append((int(d), cmd))
    return found


def kill_session(sid):
    """SIGKILL the process group ``sid`` and every other live process of session ``sid``."""
    try:
        os.killpg(sid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    for pid, _ in session_members(sid):
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def has_progress(proc):
    return any(PROGRESS.match(ln.strip()) for ln in proc.err().splitlines())


class Proc:
    """A process started in its own session (so that its whole group can be signalled and
    killed), with stdout and stderr in files (a pipe held open by an orphan would look like a
    hang)."""

    def __init__(self, ctx, cmd, *, env=None, cwd=None, stdout=None, stdin=subprocess.DEVNULL, name="proc",
                 preexec_fn=None, monitor=False):
        ctx.counter += 1
        self.cmd = [str(c) for c in cmd]
        self.errf = ctx.tmp / f"_{name}{ctx.counter}.stderr"
        self.outf = ctx.tmp / f"_{name}{ctx.counter}.stdout"
        with open(self.errf, "wb") as ef:
            if stdout is None:
                with open(self.outf, "wb") as of:
                    self.p = self._start(env, cwd or ctx.tmp, of, ef, stdin, preexec_fn)
            else:
                self.p = self._start(env, cwd or ctx.tmp, stdout, ef, stdin, preexec_fn)
        self.own_stdout = stdout is None
        self.t0 = time.monotonic()
        self.peak_rss = 0
        ctx.procs.append(self)
        if monitor:
            threading.Thread(target=self._watch_rss, daemon=True).start()

    def _watch_rss(self):
        status = Path(f"/proc/{self.p.pid}/status")
        while self.p.poll() is None:
            try:
                for line in status.read_text().splitlines():
                    if line.startswith("VmHWM:"):
                        self.peak_rss = max(self.peak_rss, int(line.split()[1]) * 1024)
            except (OSError, ValueError):
                pass
            time.sleep(0.1)

    def _start(self, env, cwd, out, err, stdin, preexec_fn):
        return subprocess.Popen(self.cmd, env=env, cwd=cwd, stdout=out, stderr=err, stdin=stdin,
                                start_new_session=True, preexec_fn=preexec_fn)

    @property
    def pid(self):
        return self.p.pid

    def err(self):
        try:
            return self.errf.read_text("utf-8", "replace")
        except OSError:
            return ""

    def alive(self):
        return self.p.poll() is None

    def elapsed(self):
        return time.monotonic() - self.t0

    def wait_until(self, pred, timeout):
        """Poll until ``pred(self)`` holds (True), the process ends or ``timeout`` passes (False)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred(self):
                return True
            if not self.alive():
                return bool(pred(self))
            time.sleep(0.1)
        return False

    def signal_group(self, sig):
        try:
            os.killpg(self.p.pid, sig)
        except ProcessLookupError:
            pass

    def finish(self, timeout, orphan_grace=5.0):
        """Wait for the end (at most ``timeout`` s from now; then kill the group: a hang)."""
        timed_out = False
        try:
            self.p.wait(timeout=max(timeout, 0.1))
        except subprocess.TimeoutExpired:
            timed_out = True
            kill_session(self.p.pid)
            self.p.wait()
        secs = self.elapsed()
        orphans = session_members(self.p.pid)
        end = time.monotonic() + orphan_grace
        while orphans and time.monotonic() < end:
            time.sleep(0.25)
            orphans = session_members(self.p.pid)
        if orphans:
            kill_session(self.p.pid)
        out = self.outf.read_bytes() if self.own_stdout and self.outf.exists() else b""
        run = Run(self.cmd, self.p.returncode, out, self.err(), secs, timed_out, orphans, self.peak_rss)
        if VERBOSE:
            tail = "\n".join("      | " + ln for ln in run.err.splitlines()[-6:])
            print(f"    $ {' '.join(self.cmd)}\n    exit {run.rc} after {secs:.1f} s"
                  f"{' (timed out)' if timed_out else ''}; stdout {len(out)} bytes\n{tail}", flush=True)
        return run

    def kill(self):
        if self.p.poll() is None:
            kill_session(self.p.pid)
            try:
                self.p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        else:
            kill_session(self.p.pid)


# ============================================================================ files
PNG_SIG = b"\x89PNG\r\n\x1a\n"
PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"


def incomplete(path: Path):
    """Why the file at ``path`` is cut or partial (None when it is complete or of a kind not checked)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    suffix = path.suffix.lower()
    if suffix == ".png" and not (data.startswith(PNG_SIG) and data.endswith(PNG_END)):
        return f"cut PNG ({len(data)} bytes)"
    if suffix == ".svg" and not data.endswith(b"</svg>\n"):
        return f"cut SVG ({len(data)} bytes)"
    if suffix == ".pdf" and not (data.startswith(b"%PDF") and data.rstrip(b"\r\n").endswith(b"%%EOF")):
        return f"cut PDF ({len(data)} bytes)"
    if suffix == ".json":
        try:
            json.loads(data)
        except ValueError:
            return f"cut JSON ({len(data)} bytes)"
    return None


def files_under(d: Path):
    """Every path under ``d`` (relative, as strings); empty when ``d`` is missing."""
    out = set()
    if not d.exists():
        return out
    for dirpath, dirnames, filenames in os.walk(d):
        for name in dirnames + filenames:
            out.add(os.path.relpath(os.path.join(dirpath, name), d))
    return out


def is_temporary(rel):
    base = os.path.basename(rel)
    return ".tmp" in base or base.startswith(".")


# ============================================================================ the case context
class Ctx:
    """One case: its temporary directory, its processes, mounts and cleanups, its verdict."""

    def __init__(self, case_id, timeout):
        self.id = case_id
        self.timeout = timeout
        self.tmp = Path(tempfile.mkdtemp(prefix="ssmc-fault-"))
        self.procs: list[Proc] = []
        self.mounts: list[Path] = []
        self.cleanups: list[Callable] = []
        self.reasons: list[str] = []
        self.info_text = None
        self.counter = 0

    # ---------------------------------------------------------------- verdict
    def fail(self, why):
        if why not in self.reasons:
            self.reasons.append(why)

    def check(self, cond, why):
        if not cond:
            self.fail(why)
        return bool(cond)

    def skip(self, why):
        raise Skip(why)

    def info(self, text):
        self.info_text = text

    # ---------------------------------------------------------------- processes
    def env(self, **changes):
        """The user's environment with ``changes`` (a value None removes the variable)."""
        e = dict(os.environ)
        for k, v in changes.items():
            if v is None:
                e.pop(k, None)
            else:
                e[k] = str(v)
        return e

    def spawn(self, cmd, **kw):
        return Proc(self, cmd, **kw)

    def run(self, cmd, *, timeout=None, **kw):
        return self.spawn(cmd, **kw).finish(self.timeout if timeout is None else timeout)

    def ssmc(self, *args, timeout=None, **kw):
        return self.run([*SSMC, *args], timeout=timeout, **kw)

    # ---------------------------------------------------------------- mounts
    def mount_tmpfs(self, path: Path, size: str, ro=False):
        path.mkdir(parents=True, exist_ok=True)
        p = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(path)],
                           capture_output=True, text=True)
        if p.returncode != 0:
            raise Skip(f"cannot mount a tmpfs ({_short(p.stderr or p.returncode, 80)})")
        self.mounts.append(path)
        if ro:
            self.remount_ro(path)
        return path

    def remount_ro(self, path: Path):
        p = subprocess.run(["mount", "-o", "remount,ro", str(path)], capture_output=True, text=True)
        if p.returncode != 0:
            raise Skip(f"cannot remount a tmpfs read-only ({_short(p.stderr, 80)})")

    # ---------------------------------------------------------------- cleanup
    def close(self):
        for p in self.procs:
            try:
                p.kill()
            except Exception:                 # noqa: BLE001 -- cleanup goes on
                pass
        for fn in reversed(self.cleanups):
            try:
                fn()
            except Exception:                 # noqa: BLE001
                pass
        for m in reversed(self.mounts):
            if subprocess.run(["umount", str(m)], capture_output=True).returncode != 0:
                subprocess.run(["umount", "-l", str(m)], capture_output=True)
        shutil.rmtree(self.tmp, ignore_errors=True)

    # ---------------------------------------------------------------- judging
    def expect(self, r: Run, rc, *, lines=None, max_lines=3, contains=(), absent=(), ref_err=None,
               ssmc_line=None, within=None, label=""):
        """The generic criteria plus simple case-specific ones; ``rc`` is an int, a tuple of ints,
        "nonzero" or None (not checked)."""
        pre = f"{label}: " if label else ""
        if r.timed_out:
            self.fail(f"{pre}hang: still running after {r.secs:.0f} s (killed); stderr: "
                      f"{_short(last_line(r.err) or '(empty)', 100)}")
            return
        notes = notice_lines(r.err, ref_err)
        first = _short(notes[0] if notes else "(no stderr)", 140)
        if "Traceback" in r.err:
            tb_end = [ln for ln in r.err.splitlines() if ln.strip()]
            self.fail(f"{pre}traceback ({_short(tb_end[-1] if tb_end else '', 110)})")
        failing = rc == "nonzero" or (isinstance(rc, int) and rc != 0) or (isinstance(rc, tuple) and 0 not in rc)
        ok_rc = (rc is None or (rc == "nonzero" and r.rc != 0) or (isinstance(rc, int) and r.rc == rc)
                 or (isinstance(rc, tuple) and r.rc in rc))
        if not ok_rc:
            want = "non-zero" if rc == "nonzero" else rc
            self.fail(f"{pre}exit {r.rc}, expected {want}; stderr: {first}")
        if lines is not None and len(notes) != lines:
            self.fail(f"{pre}{len(notes)} stderr line(s), expected {lines}: " +
                      _short(" | ".join(notes[:3]) or "(none)", 160))
        elif len(notes) > max_lines:
            self.fail(f"{pre}{len(notes)} stderr lines (at most {max_lines}): " + _short(" | ".join(notes[:3]), 160))
        if ssmc_line is None:
            ssmc_line = failing and lines != 0
        if ssmc_line and not any(ln.startswith("ssmc:") for ln in notes):
            self.fail(f"{pre}no stderr line starting 'ssmc:' ({first})")
        joined = "\n".join(notes).lower()
        for s in contains:
            alts = s if isinstance(s, tuple) else (s,)
            if not any(a.lower() in joined for a in alts):
                self.fail(f"{pre}stderr does not mention {' or '.join(repr(a) for a in alts)} ({first})")
        everything = (r.err + "\n" + r.text).lower()
        said = [a for a in absent if a.lower() in everything]
        if said:
            self.fail(f"{pre}output says {', '.join(repr(a) for a in said)} ({first})")
        if within is not None and r.secs > within:
            self.fail(f"{pre}took {r.secs:.1f} s (expected within {within:g} s)")
        if r.orphans:
            self.fail(f"{pre}{len(r.orphans)} orphan process(es) left: " +
                      _short("; ".join(f"{pid} {cmd}" for pid, cmd in r.orphans[:2]), 140))

    def outputs_complete(self, d: Path, label=""):
        """Every file under ``d`` is complete (or of a kind not checked)."""
        pre = f"{label}: " if label else ""
        if not d.exists():
            return
        for rel in sorted(files_under(d)):
            p = d / rel
            if p.is_file():
                why = incomplete(p)
                if why:
                    self.fail(f"{pre}{rel}: {why}")

    def no_leftovers(self, d: Path, before: set, label="", settle=2.0):
        """No new temporary names under ``d``; a name that vanishes within ``settle`` s (another
        process writing the shared cache) is not a leftover."""
        new = [n for n in files_under(d) - before if is_temporary(n)]
        if new and settle:
            time.sleep(settle)
            new = [n for n in files_under(d) - before if is_temporary(n)]
        if new:
            self.fail(f"{label or d}: leftover temporary file(s) {', '.join(sorted(new)[:3])}"
                      + (f" (+{len(new) - 3})" if len(new) > 3 else ""))


def last_line(err):
    ls = [ln for ln in err.splitlines() if ln.strip()]
    return ls[-1] if ls else ""


def notice_lines(err, ref_err=None):
    """stderr's non-empty lines without progress lines and without the lines ``ref_err`` (a
    clean run's stderr) also has (each counted once)."""
    lines = [ln.rstrip() for ln in err.splitlines() if ln.strip()]
    lines = [ln for ln in lines if not PROGRESS.match(ln.strip())]
    if ref_err:
        ref = [ln.rstrip() for ln in ref_err.splitlines() if ln.strip()]
        for ln in ref:
            if ln in lines:
                lines.remove(ln)
    return lines


# ============================================================================ shared helpers
_REFS: dict = {}
_REF_CTX: list = []


def _ref_ctx():
    if not _REF_CTX:
        _REF_CTX.append(Ctx("references", DEFAULT_TIMEOUT))
    return _REF_CTX[0]


def ref_simulate():
    """A clean ``simulate example2 --x0 3.5 1.5 --horizon 0.05 --json`` in the user's cache:
    (parsed JSON, stderr)."""
    if "sim" not in _REFS:
        r = _ref_ctx().ssmc(*SIM_SHORT, "--json")
        if r.rc != 0 or r.timed_out:
            raise SetupError(f"the clean reference run failed (exit {r.rc}): {_short(last_line(r.err), 100)}")
        try:
            _REFS["sim"] = (json.loads(r.out), r.err)
        except ValueError as exc:
            raise SetupError(f"the clean reference run printed no JSON ({exc})")
    return _REFS["sim"]


def same_json(ctx, r, label=""):
    """``r`` printed the reference simulate's JSON."""
    ref, _ = ref_simulate()
    pre = f"{label}: " if label else ""
    try:
        got = json.loads(r.out)
    except ValueError:
        ctx.fail(f"{pre}stdout is not JSON ({_short(r.text or '(empty)', 60)})")
        return
    if got != ref:
        keys = sorted(k for k in set(ref) | set(got) if ref.get(k) != got.get(k))
        ctx.fail(f"{pre}JSON differs from a clean run's (keys {', '.join(keys[:4])})")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_port(port, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return
        except OSError:
            time.sleep(0.2)
    raise SetupError(f"nothing listens on port {port} after {timeout:g} s")


def fill(d: Path, leave=0):
    """Fill the filesystem of ``d`` with ``d/filler.bin``, then free ``leave`` bytes of it."""
    f = d / "filler.bin"
    block = b"\0" * 4096
    fd = os.open(f, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        while True:
            os.write(fd, block)
    except OSError as exc:
        if exc.errno != errno.ENOSPC:
            raise
    finally:
        os.close(fd)
    size = f.stat().st_size
    if leave:
        os.truncate(f, max(0, size - leave))
    st = os.statvfs(d)
    return st.f_bavail * st.f_frsize


def mem_info():
    info = {}
    for line in Path("/proc/meminfo").read_text().splitlines():
        k, _, v = line.partition(":")
        info[k] = int(v.split()[0]) * 1024
    return info


def memory_cap():
    m = mem_info()
    return int(min(0.5 * m["MemTotal"], m.get("MemAvailable", m["MemTotal"]) - 2 * 2 ** 30))


def _limit_as():
    cap = memory_cap()
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))


def interrupted_ok(ctx, r, sig, label=""):
    """The signal policy: exit 130 / 143 (or killed by the signal), last line "interrupted"."""
    want = (130, -signal.SIGINT) if sig == signal.SIGINT else (143, -signal.SIGTERM)
    ctx.expect(r, want, ssmc_line=False, label=label)
    if not r.timed_out and "interrupted" not in last_line(r.err).lower():
        ctx.fail(f"{label + ': ' if label else ''}stderr does not end with an 'interrupted' line "
                 f"(last: {_short(last_line(r.err) or '(empty)', 100)})")


def next_run_clean(ctx, label="next run"):
    r = ctx.ssmc(*SIM_SHORT, timeout=60)
    ctx.expect(r, 0, ssmc_line=False, label=label)


# ============================================================================ the cases
CASES: list = []


@dataclass
class Case:
    id: str
    fn: Callable
    timeout: float = DEFAULT_TIMEOUT
    info: bool = False            # informational: reported as INFO, not judged


def case(case_id, timeout=DEFAULT_TIMEOUT, info=False, **kw):
    def deco(fn):
        CASES.append(Case(case_id, lambda ctx: fn(ctx, **kw), timeout, info))
        return fn
    return deco


# ---------------------------------------------------------------------------- 1-3 Dask
def silent_listener(ctx, reply=None, first=False):
    """A socket that accepts and never speaks; with ``reply``, it answers the first bytes it
    receives with ``reply`` and closes (or, with ``first``, sends ``reply`` at once on accepting
    and then stays silent); its port."""
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(64)
    srv.settimeout(0.2)
    conns, stop = [], threading.Event()

    def answer(c):
        try:
            c.settimeout(10)
            if not first:
                c.recv(65536)
            c.sendall(reply)
            if not first:
                c.close()
        except OSError:
            pass

    def loop():
        while not stop.is_set():
            try:
                c, _ = srv.accept()
                conns.append(c)
                if reply is not None:
                    threading.Thread(target=answer, args=(c,), daemon=True).start()
            except socket.timeout:
                continue
            except OSError:
                break
    th = threading.Thread(target=loop, daemon=True)
    th.start()

    def close():
        stop.set()
        th.join(2)
        for c in conns:
            c.close()
        srv.close()
    ctx.cleanups.append(close)
    return srv.getsockname()[1]


@case("dask/silent-listener", timeout=45)
def _dask_silent(ctx):
    port = silent_listener(ctx)
    addr = f"127.0.0.1:{port}"
    r = ctx.ssmc(*MAP_SMALL, "--scheduler", f"tcp://{addr}")
    ctx.expect(r, 2, lines=1, contains=[addr], within=25)


@case("dask/http-server", timeout=45)
def _dask_http(ctx):
    port = free_port()
    ctx.spawn([PY, "-m", "http.server", str(port), "--bind", "127.0.0.1"], name="http")
    wait_port(port, 15)
    r = ctx.ssmc(*MAP_SMALL, "--scheduler", f"tcp://127.0.0.1:{port}")
    ctx.expect(r, 2, lines=1, absent=["allocate", "EiB"], within=25)


HTTP_400 = (b"HTTP/1.0 400 Bad Request\r\nServer: fault-matrix\r\nContent-Type: text/html\r\n"
            b"Connection: close\r\n\r\n<html><body>Bad request</body></html>\n")


@case("dask/http-responder", timeout=45)
@case("dask/http-400-at-once", timeout=45, first=True)
def _dask_http_responder(ctx, first=False):
    # a server that answers whatever it is sent with an HTTP 400 (Dask then reads "HTTP/1.0" as a
    # frame length: "Unable to allocate 3.01 EiB"), or that sends it as soon as it accepts
    port = silent_listener(ctx, reply=HTTP_400, first=first)
    r = ctx.ssmc(*MAP_SMALL, "--scheduler", f"tcp://127.0.0.1:{port}")
    ctx.expect(r, 2, lines=1, absent=["allocate", "EiB"], within=25)


def dask_cluster(ctx):
    """A scheduler and one worker (one process, one thread); (address, scheduler, worker)."""
    if not Path(DASK).exists():
        raise Skip(f"no dask command at {DASK}")
    port = free_port()
    sched = ctx.spawn([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                      name="scheduler")
    wait_port(port, 40)
    worker = ctx.spawn([DASK, "worker", f"tcp://127.0.0.1:{port}", "--nworkers", "1", "--nthreads", "1",
                        "--no-dashboard", "--local-directory", str(ctx.tmp / "dask-worker")], name="worker")
    if not worker.wait_until(lambda p: "Registered to" in p.err(), 60):
        raise SetupError(f"the worker did not register: {_short(last_line(worker.err()), 100)}")
    return f"tcp://127.0.0.1:{port}", sched, worker


def _dask_lose(ctx, victim):
    addr, sched, worker = dask_cluster(ctx)
    m = ctx.spawn([*SSMC, "map", "example2", "--controller", "robust", "--grid", "8", "--horizon", "20",
                   "--scheduler", addr], name="map")
    if not m.wait_until(has_progress, 60):
        raise SetupError(f"the map showed no progress (exit {m.p.poll()}): {_short(last_line(m.err()), 100)}")
    if not m.alive():
        raise SetupError("the map ended before the fault")
    (worker if victim == "worker" else sched).kill()
    r = m.finish(ctx.timeout - m.elapsed())
    ctx.expect(r, 2)


@case("dask/lost-worker-mid-map")
def _dask_lost_worker(ctx):
    _dask_lose(ctx, "worker")


@case("dask/lost-scheduler-mid-map")
def _dask_lost_scheduler(ctx):
    _dask_lose(ctx, "scheduler")


@case("dask/workers2-sigterm-no-orphans", timeout=90)
def _dask_orphans(ctx):
    # SIGTERM to the ssmc process only (not its group): its local cluster must not outlive it
    m = ctx.spawn([*SSMC, "map", "example2", "--controller", "robust", "--grid", "6", "--workers", "2"], name="map")
    started = m.wait_until(has_progress, 30)
    if not m.alive():
        raise SetupError(f"the map ended before the signal (exit {m.p.returncode})")
    if not started:
        raise SetupError("no progress line within 30 s")
    before = len(session_members(m.pid))
    os.kill(m.pid, signal.SIGTERM)
    r = m.finish(60, orphan_grace=10)
    ctx.check(before > 1, f"setup: the map had no worker processes to orphan ({before} in its session)")
    ctx.expect(r, None, max_lines=99, ssmc_line=False)


# ---------------------------------------------------------------------------- 4 signals
SIGNAL_CMDS = {
    "simulate": [*SIM, "--horizon", "10000"],
    "figures": ["figures", "--out", "{out}", "--format", "png,svg", "--horizon-scale", "0.1", "--no-progress"],
    "map-workers2": ["map", "example2", "--controller", "robust", "--grid", "6", "--workers", "2"],
}


def _signal_case(ctx, what, sig):
    out = ctx.tmp / "out"
    cmd = [a.replace("{out}", str(out)) for a in SIGNAL_CMDS[what]]
    cache_before = files_under(USER_CACHE)
    p = ctx.spawn([*SSMC, *cmd], name=what)
    if what == "simulate":        # the P.2 warning comes before the run; the run takes ~8 s
        ready = p.wait_until(lambda q: q.err().strip() != "" and q.elapsed() > 2.5, 20)
    elif what == "figures":       # fig1 takes ~2.5 s, fig2..fig7 follow
        ready = p.wait_until(lambda q: q.elapsed() > 4.0 or (out / "fig2.png").exists(), 20)
    else:                         # the first chunk done
        ready = p.wait_until(has_progress, 40)
    if not p.alive():
        raise SetupError(f"the command ended before the signal (exit {p.p.returncode})")
    if not ready:
        raise SetupError("the command showed no sign of work before the signal")
    p.signal_group(sig)
    r = p.finish(60)
    interrupted_ok(ctx, r, sig)
    ctx.outputs_complete(out, "--out")
    ctx.no_leftovers(out, set(), "--out")
    ctx.no_leftovers(USER_CACHE, cache_before, "cache")
    next_run_clean(ctx)


for _what in SIGNAL_CMDS:
    for _sig in (signal.SIGINT, signal.SIGTERM):
        CASES.append(Case(f"signal/{_sig.name}/{_what}", (lambda w, s: lambda ctx: _signal_case(ctx, w, s))(_what, _sig),
                          DEFAULT_TIMEOUT))


# ---------------------------------------------------------------------------- 5 full disk
@case("full-disk/figures-64k")
@case("full-disk/figures-200k", size="200k")   # fig1.png fits, fig1.svg does not: a cut mid-sequence
def _full_figures(ctx, size="64k"):
    disk = ctx.mount_tmpfs(ctx.tmp / "disk", size)
    r = ctx.ssmc("figures", "--out", disk / "figs", "--format", "png,svg", "--horizon-scale", "0.1", "--no-progress")
    ctx.expect(r, 2, lines=1, contains=[str(disk), "No space left"])
    ctx.outputs_complete(disk)
    ctx.no_leftovers(disk, set(), "disk", settle=0)


def _full_map(ctx, suffix, as_json, keep_old=False):
    # a clean run first: the map file it writes must be larger than the room left on the disk
    ref = ctx.tmp / f"ref.{suffix}"
    args = ["map", "example2", "--controller", "nominal", "--grid", "4", "--horizon", "0.05", "--no-progress"]
    rr = ctx.ssmc(*args, "--out", ref, *(["--json"] if as_json else []))
    if rr.rc != 0 or not ref.exists() or incomplete(ref):
        raise SetupError(f"the clean run failed (exit {rr.rc}): {_short(last_line(rr.err), 100)}")
    disk = ctx.mount_tmpfs(ctx.tmp / "disk", "64k")
    target = disk / f"map.{suffix}"
    old = b""
    if keep_old:
        old = (b'<?xml version="1.0" encoding="utf-8"?>\n<svg xmlns="http://www.w3.org/2000/svg" '
               b'width="10" height="10"><rect width="10" height="10"/></svg>\n')
        target.write_bytes(old)
    room = fill(disk, 0 if keep_old else 4096)
    if room >= ref.stat().st_size:
        raise SetupError(f"the disk has room for the map ({room} >= {ref.stat().st_size} bytes)")
    before = files_under(disk)
    r = ctx.ssmc(*args, "--out", target, *(["--json"] if as_json else []))
    ctx.expect(r, "nonzero", absent=["AttributeError"])
    if as_json:
        try:
            ctx.check("counts" in json.loads(r.out), "the JSON printed has no counts")
        except ValueError:
            ctx.fail(f"no JSON on stdout although only the save failed ({_short(r.text or '(empty)', 60)})")
    else:
        ctx.check("safe and converged" in r.text, "the counts were not printed although only the save failed")
    if keep_old:
        ctx.check(target.exists() and target.read_bytes() == old, "the old map.svg was not kept byte for byte")
    ctx.outputs_complete(disk)
    ctx.no_leftovers(disk, before, "disk", settle=0)


CASES += [
    Case("full-disk/map-svg", lambda ctx: _full_map(ctx, "svg", False)),
    Case("full-disk/map-pdf", lambda ctx: _full_map(ctx, "pdf", False)),
    Case("full-disk/map-svg-json", lambda ctx: _full_map(ctx, "svg", True)),
    Case("full-disk/map-pdf-json", lambda ctx: _full_map(ctx, "pdf", True)),
    Case("full-disk/map-svg-old-file-kept", lambda ctx: _full_map(ctx, "svg", False, keep_old=True)),
]


# ---------------------------------------------------------------------------- 6 full cache
@case("full-cache/simulate")
def _full_cache(ctx):
    _, ref_err = ref_simulate()
    cache = ctx.mount_tmpfs(ctx.tmp / "cache", "16k")
    room = fill(cache, 4096)
    before = files_under(cache)
    r = ctx.ssmc(*SIM_SHORT, "--json", env=ctx.env(SSMC_CACHE_DIR=cache))
    ctx.expect(r, 0, lines=1, ref_err=ref_err,
               contains=[str(cache), ("not usable", "full", "no space"), ("using", "fall")])
    if r.rc == 0:
        same_json(ctx, r)
    ctx.no_leftovers(cache, before, f"cache ({room} bytes free)", settle=0)


# ---------------------------------------------------------------------------- 7 read-only
@case("read-only/out-map")
def _ro_out_map(ctx):
    ro = ctx.mount_tmpfs(ctx.tmp / "ro", "64k", ro=True)
    r = ctx.ssmc(*MAP_SMALL, "--out", ro / "map.svg")
    ctx.expect(r, 2, lines=1)


@case("read-only/out-figures")
def _ro_out_figures(ctx):
    ro = ctx.mount_tmpfs(ctx.tmp / "ro", "64k", ro=True)
    r = ctx.ssmc("figures", "--out", ro / "figs", "--format", "svg", "--horizon-scale", "0.1", "--no-progress")
    ctx.expect(r, 2, lines=1)


def _ro_cache(ctx, where):
    _, ref_err = ref_simulate()
    cache = ctx.mount_tmpfs(ctx.tmp / "ro", "64k", ro=True) if where == "tmpfs" else Path("/proc/ssmc-x")
    r = ctx.ssmc(*SIM_SHORT, "--json", env=ctx.env(SSMC_CACHE_DIR=cache))
    ctx.expect(r, 0, lines=1, ref_err=ref_err, contains=[str(cache), "not usable"])
    if r.rc == 0:
        same_json(ctx, r)


CASES += [Case("read-only/cache-tmpfs", lambda ctx: _ro_cache(ctx, "tmpfs")),
          Case("read-only/cache-proc", lambda ctx: _ro_cache(ctx, "proc"))]


# ---------------------------------------------------------------------------- 8 sizes
def _largest_grid_named(line, k):
    return any(2 <= int(n) < k for n in re.findall(r"(?:grid|\bK)[^0-9\n]{0,24}(\d+)", line))


REFUSE_RSS = 2 ** 30   # a refusal comes before the allocation: the process stays this small


def _refused_early(ctx, r):
    if r.timed_out:
        return
    ctx.check(r.rc is None or r.rc >= 0, f"killed by signal {-(r.rc or 0)}")
    if r.peak_rss > REFUSE_RSS:
        ctx.fail(f"not refused up front: it allocated {r.peak_rss / 2 ** 30:.1f} GiB first "
                 f"(under RLIMIT_AS {memory_cap() / 2 ** 30:.1f} GiB)")


def _size_map(ctx, example, k):
    r = ctx.ssmc("map", example, "--controller", "nominal", "--grid", str(k), "--no-progress",
                 preexec_fn=_limit_as, monitor=True, timeout=60)
    ctx.expect(r, 2, contains=["memory"], absent=["Unable to allocate"], within=15)
    _refused_early(ctx, r)
    if not r.timed_out and r.rc == 2 and not any(_largest_grid_named(ln, k) for ln in notice_lines(r.err)):
        ctx.fail("the message does not name the largest grid that fits")


CASES += [Case("sizes/map-example3-grid2000", lambda ctx: _size_map(ctx, "example3", 2000), 60),
          Case("sizes/map-example2-grid20000", lambda ctx: _size_map(ctx, "example2", 20000), 60)]


@case("sizes/simulate-max-memory-1T")
def _size_sim(ctx):
    _, ref_err = ref_simulate()
    r = ctx.ssmc(*SIM, "--controller", "nominal", "--horizon", "20000", "--max-memory", "1T",
                 preexec_fn=_limit_as, monitor=True)
    if r.rc == 0:   # a one-line cap notice and a success
        ctx.expect(r, 0, lines=1, ref_err=ref_err, contains=["memory"], absent=["Unable to allocate"])
        ctx.check(r.peak_rss <= memory_cap(), "used more memory than the machine can give")
    else:           # refused: larger than the machine's memory (before allocating it)
        ctx.expect(r, 2, absent=["Unable to allocate"], contains=["memory"], within=15)
        _refused_early(ctx, r)


# ---------------------------------------------------------------------------- 9 bounds
def find_box_in_d():
    """A small box for example2 whose 3 x 3 grid lies inside D (checked by ssmc itself)."""
    if "box" not in _REFS:
        code = textwrap.dedent("""
            import itertools, json, numpy as np
            from ssmc import examples
            un = examples.get("example2").energy.cbf.unsafe
            for cx, cy, r in [(2.0, 0.0, 0.1), (2.0, 0.0, 0.05), (2.0, 0.0, 0.2)]:
                pts = itertools.product(np.linspace(cx - r, cx + r, 3), np.linspace(cy - r, cy + r, 3))
                if all(float(un.level_value(np.array(p))) < 0 for p in pts):
                    print(json.dumps([cx - r, cx + r, cy - r, cy + r])); break
        """)
        p = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=120, cwd=tempfile.gettempdir())
        if p.returncode != 0 or not p.stdout.strip():
            raise SetupError(f"no box inside D found: {_short(p.stderr.strip().splitlines()[-1:] or p.stdout, 100)}")
        _REFS["box"] = [repr(float(v)) for v in json.loads(p.stdout)]
    return _REFS["box"]


@case("bounds/overflow")
def _bounds_overflow(ctx):
    r = ctx.ssmc("map", "example2", "--controller", "nominal", "--grid", "3", "--horizon", "0.05", "--no-progress",
                 "--bounds", "-1e308", "1.7e308", "-1", "1")
    ctx.expect(r, 2, contains=["--bounds"], absent=["X0[0]"])


def _bounds_in_d(ctx, controller):
    box = find_box_in_d()
    r = ctx.ssmc("map", "example2", "--controller", controller, "--grid", "3", "--horizon", "0.05", "--no-progress",
                 "--bounds", *box)
    ctx.expect(r, 2, contains=["--bounds"], absent=["reshape"])


CASES += [Case("bounds/all-in-D-robust", lambda ctx: _bounds_in_d(ctx, "robust")),
          Case("bounds/all-in-D-smc", lambda ctx: _bounds_in_d(ctx, "smc"))]


# ---------------------------------------------------------------------------- 10 -W error
@case("warnings/W-error-simulate")
def _w_error(ctx):
    r = ctx.run([PY, "-W", "error", "-m", "ssmc", *SIM_SHORT])
    if r.rc == 0:   # the warning printed as a line, not raised
        ctx.expect(r, 0, ssmc_line=False)
        ctx.check("verdict" in r.text, "exit 0 but no result on stdout")
        ctx.check(any("P.2" in ln for ln in notice_lines(r.err)), "the P.2 warning was not printed")
    else:           # or one line
        ctx.expect(r, "nonzero", lines=1)


# ---------------------------------------------------------------------------- 11 no temporary directory
NO_TMP_SCRIPT = ('mount -t tmpfs -o ro,size=4k tmpfs /tmp && mount -t tmpfs -o ro,size=4k tmpfs /var/tmp '
                 '&& cd /tmp && exec "$@"')


def _no_tmp(ctx, args, must_succeed):
    if not shutil.which("unshare"):
        raise Skip("no unshare: cannot make every temporary directory unwritable")
    shm = Path(tempfile.mkdtemp(prefix="ssmc-fault-", dir="/dev/shm")) if Path("/dev/shm").is_dir() else None
    if shm is None:
        raise Skip("no /dev/shm for a HOME file outside /tmp")
    ctx.cleanups.append(lambda: shutil.rmtree(shm, ignore_errors=True))
    home = shm / "home-is-a-file"
    home.write_text("")
    env = ctx.env(TMPDIR="/nonexistent-dir", TEMP=None, TMP=None, HOME=home, SSMC_CACHE_DIR=USER_CACHE,
                  MPLCONFIGDIR=None, XDG_CACHE_HOME=None, XDG_CONFIG_HOME=None)
    wrap = ["unshare", "-m", "--propagation", "private", "sh", "-c", NO_TMP_SCRIPT, "sh"]
    probe = ctx.run([*wrap, PY, "-c", "import tempfile; print(tempfile.gettempdir())"], env=env, timeout=30)
    if probe.rc == 0:
        raise SetupError(f"a temporary directory is still usable ({_short(probe.text, 60)})")
    if "No usable temporary directory" not in probe.err:
        raise Skip(f"cannot build the namespace: {_short(last_line(probe.err), 100)}")
    r = ctx.run([*wrap, *SSMC, *args], env=env)
    if must_succeed or r.rc == 0:
        ctx.expect(r, 0, ssmc_line=False)
    else:
        ctx.expect(r, "nonzero", lines=1)


CASES += [Case("no-tmpdir/check", lambda ctx: _no_tmp(ctx, ["check"], True)),
          Case("no-tmpdir/simulate", lambda ctx: _no_tmp(ctx, SIM_SHORT, False))]


# ---------------------------------------------------------------------------- 12 stdout
def _bash(ctx, script, args, **kw):
    return ctx.run(["bash", "-c", script, "bash", *args], **kw)


@case("stdout/closed")
def _stdout_closed(ctx):
    _, ref_err = ref_simulate()
    r = _bash(ctx, 'exec "$@" >&-', [*SSMC, *SIM_SHORT])
    ctx.expect(r, "nonzero", lines=1, ref_err=ref_err)


@case("stdout/broken-pipe-head")
def _stdout_head(ctx):
    _, ref_err = ref_simulate()
    r = _bash(ctx, '"$@" | head -c 10; exit "${PIPESTATUS[0]}"', [*SSMC, *SIM_SHORT, "--json"])
    ctx.expect(r, 0, lines=0, ref_err=ref_err)
    ctx.check(len(r.out) == 10, f"head printed {len(r.out)} bytes, expected 10")


@case("stdout/broken-pipe-reader-gone")
def _stdout_gone(ctx):
    # the reader exits at once: the write meets a pipe without reader for certain
    _, ref_err = ref_simulate()
    r = _bash(ctx, '"$@" | true; exit "${PIPESTATUS[0]}"', [*SSMC, *SIM_SHORT, "--json"])
    ctx.expect(r, 0, lines=0, ref_err=ref_err)


@case("stdout/dev-full")
def _stdout_full(ctx):
    _, ref_err = ref_simulate()
    with open("/dev/full", "wb") as full:
        r = ctx.ssmc(*SIM_SHORT, stdout=full)
    ctx.expect(r, "nonzero", lines=1, ref_err=ref_err)


# ---------------------------------------------------------------------------- 13 the stamp
def _stamp(ctx, action):
    (ctx.tmp / ".ci").mkdir()
    shutil.copy2(ROOT / ".ci" / "verify_stamp.py", ctx.tmp / ".ci" / "verify_stamp.py")
    (ctx.tmp / "_build" / ".nbval-verified").mkdir(parents=True)
    extra = ["--", "true"] if action in ("run", "ensure") else []
    r = ctx.run([PY, ctx.tmp / ".ci" / "verify_stamp.py", action, *extra], cwd=ctx.tmp)
    lines = [ln for ln in (r.text + "\n" + r.err).splitlines() if ln.strip()]
    ctx.expect(r, "nonzero", max_lines=99, ssmc_line=False, absent=["IsADirectoryError"])
    if action == "check":
        ctx.check(len(lines) == 1, f"{len(lines)} output lines, expected 1: {_short(' | '.join(lines[:3]), 140)}")
    else:
        ctx.check(len(lines) <= 3, f"{len(lines)} output lines (at most 3): {_short(' | '.join(lines[:3]), 140)}")


CASES += [Case("stamp-is-a-directory/check", lambda ctx: _stamp(ctx, "check")),
          Case("stamp-is-a-directory/run", lambda ctx: _stamp(ctx, "run")),
          Case("stamp-is-a-directory/ensure", lambda ctx: _stamp(ctx, "ensure"))]


# ---------------------------------------------------------------------------- 14 kept from round one
def _sigkill_cold(ctx, at):
    cache = ctx.tmp / "cache"
    env = ctx.env(SSMC_CACHE_DIR=cache)
    p = ctx.spawn([*SSMC, *SIM_SHORT, "--json"], env=env, name="cold")
    p.wait_until(lambda q: q.elapsed() >= at, at + 5)
    if not p.alive():
        raise SetupError(f"the cold run ended before {at:g} s (exit {p.p.returncode})")
    p.signal_group(signal.SIGKILL)
    p.finish(10)
    _, ref_err = ref_simulate()
    r = ctx.ssmc(*SIM_SHORT, "--json", env=env)
    ctx.expect(r, 0, max_lines=1, ref_err=ref_err)     # at most one repair notice
    if r.rc == 0:
        same_json(ctx, r)


for _at in (0.3, 1.0, 2.0, 3.0):
    CASES.append(Case(f"kept/sigkill-cold-run-at-{_at:g}s", (lambda a: lambda ctx: _sigkill_cold(ctx, a))(_at)))


@case("kept/c-locale-non-ascii-out")
def _c_locale(ctx):
    out = ctx.tmp / "ü-figs"
    env = ctx.env(LC_ALL="C", LANG=None, LANGUAGE=None, LC_CTYPE=None, PYTHONUTF8=None, PYTHONIOENCODING=None)
    r = ctx.ssmc("figures", "--out", out, "--format", "svg", "--horizon-scale", "0.1", "--no-progress", env=env)
    ctx.expect(r, 0)
    names = sorted(files_under(out))
    ctx.check(names == [f"fig{i}.svg" for i in range(1, 8)], f"--out holds {names}")
    ctx.outputs_complete(out)


@case("kept/dt-5e-324")
def _dt_tiny(ctx):
    _, ref_err = ref_simulate()
    r = ctx.ssmc(*SIM, "--dt", "5e-324")
    ctx.expect(r, 2, lines=1, ref_err=ref_err)


def point_on_dd():
    """A float x0 of example2 with d(x0) == 0.0 exactly (bisection along x2, as tests/library/test_inputs.py)."""
    if "dd" not in _REFS:
        code = textwrap.dedent("""
            import json, numpy as np
            from ssmc import examples
            un = examples.get("example2").energy.cbf.unsafe
            d = lambda p: float(un.level_value(np.array(p)))
            def find():
                for x1 in np.linspace(2.0, 2.5, 400):
                    lo, hi = 0.0, 0.999
                    for _ in range(200):
                        mid = 0.5 * (lo + hi)
                        if mid in (lo, hi):
                            break
                        v = d([x1, mid])
                        if v == 0.0:
                            return [float(x1), mid]
                        lo, hi = (mid, hi) if v < 0 else (lo, mid)
                    for c in (lo, hi):
                        if d([x1, c]) == 0.0:
                            return [float(x1), c]
            print(json.dumps(find()))
        """)
        p = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=120, cwd=tempfile.gettempdir())
        pt = json.loads(p.stdout) if p.returncode == 0 and p.stdout.strip() else None
        if not pt:
            raise Skip("no float point with d(x) == 0 found")
        _REFS["dd"] = [repr(v) for v in pt]
    return _REFS["dd"]


@case("kept/x0-on-boundary-of-D")
def _x0_dd(ctx):
    x0 = point_on_dd()
    r = ctx.ssmc("simulate", "example2", "--x0", *x0, "--horizon", "0.05")
    ctx.expect(r, 2, contains=["boundary"])


@case("kept/strict-map-json-non-finite")
def _strict_json(ctx):
    r = ctx.ssmc("map", "example2", "--controller", "nominal", "--grid", "3", "--horizon", "0.05", "--json",
                 "--no-progress")
    ctx.expect(r, 0, ssmc_line=False)

    def refuse(c):
        raise ValueError(f"non-strict JSON constant {c}")
    try:
        data = json.loads(r.out, parse_constant=refuse)
        ctx.check(any(v is None for v in data.get("final_norm", [])),
                  "setup: no non-finite (null) cell in the map")
    except ValueError as exc:
        ctx.fail(f"the map JSON is not strict: {_short(exc, 100)}")


# ---------------------------------------------------------------------------- 15 claims (informational)
@case("claims/numba-disable-jit-map", info=True, timeout=300)
def _no_jit(ctx):
    args = ["map", "example2", "--controller", "robust", "--grid", "4", "--horizon", "2", "--json", "--no-progress"]
    a = ctx.ssmc(*args)
    b = ctx.ssmc(*args, env=ctx.env(NUMBA_DISABLE_JIT="1"), timeout=ctx.timeout - a.secs)
    for label, r in (("numba", a), ("NUMBA_DISABLE_JIT=1", b)):
        if r.rc != 0 or r.timed_out:
            raise SetupError(f"{label} map failed (exit {r.rc}, {r.secs:.0f} s): {_short(last_line(r.err), 90)}")
    ja, jb = json.loads(a.out), json.loads(b.out)
    ca, cb = ja["counts"], jb["counts"]
    cells = sum(x != y for x, y in zip(ja["verdict"], jb["verdict"]))

    def gap(key):
        d = [abs(x - y) for x, y in zip(ja.get(key) or [], jb.get(key) or []) if x is not None and y is not None]
        return f"max |d {key}| {max(d):.3g}" if d else f"no {key} to compare"
    same = "JSON identical byte for byte" if a.out == b.out else f"{gap('min_level')}, {gap('final_norm')}"
    ctx.info(("counts agree" if ca == cb else f"counts differ: numba {ca} vs no-JIT {cb}") +
             f"; {cells} cell verdict(s) differ; {same}; {a.secs:.0f} s vs {b.secs:.0f} s")


# ============================================================================ the runner
def run_case(c: Case, timeout_scale=1.0):
    ctx = Ctx(c.id, c.timeout * timeout_scale)
    t0 = time.monotonic()
    status, why = "PASS", ""
    try:
        c.fn(ctx)
        if c.info:
            status, why = "INFO", ctx.info_text or ""
        elif ctx.reasons:
            status, why = "FAIL", "; ".join(ctx.reasons)
    except Skip as exc:
        status, why = "SKIP", str(exc)
    except SetupError as exc:
        status, why = "FAIL", f"setup: {exc}"
    except Exception as exc:                       # noqa: BLE001 -- a broken case must not stop the matrix
        tb = traceback.extract_tb(exc.__traceback__)[-1]
        status, why = "FAIL", f"setup: {type(exc).__name__}: {_short(exc, 100)} (line {tb.lineno})"
    finally:
        ctx.close()
    return {"id": c.id, "status": status, "seconds": round(time.monotonic() - t0, 1), "why": why}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", metavar="SUBSTR", help="run only the cases whose id contains SUBSTR")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON to FILE")
    ap.add_argument("--timeout-scale", type=float, default=1.0, help="multiply every case's timeout")
    ap.add_argument("--verbose", action="store_true", help="show every process's command, exit and stderr tail")
    args = ap.parse_args(argv)
    global VERBOSE
    VERBOSE = args.verbose
    cases = [c for c in CASES if not args.only or args.only in c.id]
    if args.list:
        for c in cases:
            print(f"{c.id}  (timeout {c.timeout:g} s{', informational' if c.info else ''})")
        return 0
    if not cases:
        print(f"no case matches {args.only!r}", file=sys.stderr)
        return 2
    print(f"fault matrix: {len(cases)} case(s); python {PY}; cache {USER_CACHE}", flush=True)
    t0 = time.monotonic()
    results = []
    # Ctrl-C or SIGTERM stops the harness, cleaning up the case it is in (processes, mounts)
    def on_term(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, on_term)
    try:
        for c in cases:
            res = run_case(c, args.timeout_scale)
            results.append(res)
            print(f"{res['status']:<4}  {res['id']}  {res['seconds']:.1f}" + (f"  {res['why']}" if res["why"] else ""),
                  flush=True)
    except KeyboardInterrupt:
        print(f"fault matrix: interrupted after {len(results)} of {len(cases)} case(s)", file=sys.stderr)
        return 130
    finally:
        for ctx in _REF_CTX:
            ctx.close()
    judged = [r for r in results if r["status"] in ("PASS", "FAIL")]
    passed = sum(r["status"] == "PASS" for r in judged)
    skipped = sum(r["status"] == "SKIP" for r in results)
    info = sum(r["status"] == "INFO" for r in results)
    wall = time.monotonic() - t0
    extra = [f"{skipped} skipped"] * bool(skipped) + [f"{info} informational"] * bool(info)
    print(f"{len(judged)} cases, {passed} survived" + (f" ({', '.join(extra)})" if extra else "") +
          f"; wall time {wall:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps({"cases": results, "total": len(judged), "survived": passed,
                                               "skipped": skipped, "informational": info,
                                               "wall_seconds": round(wall, 1)}, indent=1) + "\n")
    return 0 if passed == len(judged) and not skipped else 1


if __name__ == "__main__":
    sys.exit(main())
