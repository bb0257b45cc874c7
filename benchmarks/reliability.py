"""Tries every class of bad input, option value and fault on the command line, as a new
user would, and writes the table of what happened into RELIABILITY.md:

    python benchmarks/reliability.py [--jobs 2] [--only KIND] [--quick] [--seed 0]

Each case (benchmarks/reliability_cases.py) runs `python -m lidarslam ...` in its own
folder, in a child process with a 6 GiB address-space limit and a time limit (60 s;
then SIGINT, to see that the run stops). Outcomes: ``error`` (exit 2, one line
"lidarslam: error: ..."), ``ok`` (exit 0), ``interrupted`` (exit 128 + the signal,
one line), and the failures: ``traceback``, ``panic``, ``timeout`` (and whether SIGINT
then stopped it), ``killed`` (by a signal: memory, abort), ``torn output`` (a folder
that is neither the previous complete run nor a complete new one, or a stray temporary
file), ``other``. A case also fails if its outcome is not one it expects (e.g. exit 0
on a file that cannot be a log).
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _report  # noqa: E402
import reliability_cases as rc  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT_MD = ROOT / "RELIABILITY.md"
TIME_LIMIT = 60.0
MEMORY_LIMIT = 6 * 2**30
RUN_FILES = {"trajectory.tum", "ground_truth.tum", "map.pgm", "map.yaml", "map.png", "graph.g2o", "metrics.json"}
FAILURES = ("traceback", "panic", "timeout", "killed", "torn output", "other")


@dataclass
class Result:
    case: rc.Case
    outcome: str
    expected: bool
    seconds: float
    rss_mb: float
    message: str


def _limits(file_size: int | None):
    def apply() -> None:
        # As from a terminal: SIGHUP and SIGINT not inherited as ignored (under nohup, or
        # a background job of a shell, they are, and stay so in lidarslam, as they should).
        for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(s, signal.SIG_DFL)
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
        if file_size is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size, file_size))

    return apply


def _wait(child: subprocess.Popen, timeout: float) -> tuple[int | None, float]:
    """Exit status (None: still running at ``timeout``) and peak RSS (MiB) of ``child``."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        pid, status, usage = os.wait4(child.pid, os.WNOHANG)
        if pid:
            child.returncode = os.waitstatus_to_exitcode(status)
            return child.returncode, usage.ru_maxrss / 1024.0
        time.sleep(0.01)
    return None, 0.0


def classify(code: int | None, err: str, case: rc.Case) -> tuple[str, str]:
    lines = [line for line in err.strip().splitlines() if line.strip()]
    last = lines[-1] if lines else ""
    if "Traceback (most recent call last)" in err:
        what = next((line for line in reversed(lines) if line and not line.startswith(" ")), last)
        if "lidarslam" not in err:  # e.g. Ctrl-C in the interpreter's first milliseconds
            what += " (in Python's own start-up: no lidarslam code in the traceback)"
        return "traceback", what
    if "panicked" in err:
        return "panic", next(line for line in lines if "panicked" in line)
    if code is None:
        return "timeout", last
    if code < 0:
        return "killed", f"signal {signal.Signals(-code).name}"
    errors = [line for line in lines if line.startswith("lidarslam: error:")]
    if code == 2 and len(errors) == 1 and last == errors[0]:
        return "error", last
    if code == 0:
        return "ok", next((line for line in lines if "warning" in line), "")
    if code > 128 and last.startswith("lidarslam: interrupted"):
        return "interrupted", last
    return "other", f"exit {code}: {last}"


def integrity(d: Path, previous: dict[str, bytes] | None) -> str | None:
    """What is wrong with the output folder a case left, or None."""
    stray = [p.name for p in d.iterdir() if p.name.startswith(".")]
    if stray:
        return f"stray temporary files: {', '.join(stray)}"
    out = d / "out"
    if previous is None or not out.exists():
        return None if previous is None else "the previous run's folder is gone"
    files = {p.name: p.read_bytes() for p in out.iterdir()}
    if files == previous:
        return None
    if set(files) != RUN_FILES:
        return f"a mixed folder: {', '.join(sorted(files))}"
    return None


def run_case(case: rc.Case, base: Path, work: Path, previous: dict[str, bytes]) -> Result:
    d = Path(tempfile.mkdtemp(prefix="case-", dir=work))
    case.setup(d)
    if case.tags.get("needs_log"):
        shutil.copy(base / "short.log", d / "short.log")
    if "{d}/sim" in " ".join(case.args):
        shutil.copytree(base / "sim", d / "sim")
    if case.tags.get("previous"):
        shutil.copytree(base / "previous", d / "out")
    args = [a.replace("{d}", str(d)) for a in case.args]
    t0 = time.monotonic()
    # stderr through a pipe, not a file: a file-size limit of 0 would swallow the message.
    child = subprocess.Popen([sys.executable, "-m", "lidarslam", *args], cwd=d, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, preexec_fn=_limits(case.file_size))
    chunks: list[bytes] = []
    reader = threading.Thread(target=lambda: chunks.extend(iter(lambda: child.stderr.read(4096), b"")), daemon=True)
    reader.start()
    code = None
    if case.signal_after is not None:
        sig, delay = case.signal_after
        code, rss = _wait(child, delay)
        if code is None:
            child.send_signal(sig)
    if code is None:
        code, rss = _wait(child, TIME_LIMIT)
    stopped = ""
    if code is None:
        child.send_signal(signal.SIGINT)
        late, rss = _wait(child, 10.0)
        stopped = "; SIGINT then stopped it" if late is not None else "; SIGINT did not stop it within 10 s"
        if late is None:
            child.kill()
            child.wait()
    seconds = time.monotonic() - t0
    reader.join(10.0)
    err = b"".join(chunks).decode(errors="replace")
    outcome, message = classify(code, err, case)
    if outcome == "timeout":
        message += stopped
    problem = integrity(d, previous if case.tags.get("previous") else None)
    if problem and outcome not in ("traceback", "panic", "timeout", "killed"):
        outcome, message = "torn output", problem
    shutil.rmtree(d, ignore_errors=True)
    return Result(case, outcome, outcome in case.expect, seconds, rss, message)


def prepare(base: Path) -> dict[str, bytes]:
    """The shared inputs: a simulated room (sim/), its first 80 scans (short.log), and a
    complete earlier run (previous/); returns the earlier run's files."""
    py = [sys.executable, "-m", "lidarslam"]
    subprocess.run([*py, "simulate", "--out", str(base / "sim"), "--seed", "5"], check=True, capture_output=True)
    lines = (base / "sim" / "scans.log").read_text().splitlines()
    kept, n = [], 0
    for line in lines:
        n += line.startswith("FLASER")
        if n <= 80:
            kept.append(line)
    (base / "short.log").write_text("\n".join(kept) + "\n")
    subprocess.run([*py, "run", str(base / "sim"), "--matcher", "pattern", "--out", str(base / "previous")], check=True,
                   capture_output=True)
    return {p.name: p.read_bytes() for p in (base / "previous").iterdir()}


def all_cases(base: Path, seed: int, quick: bool) -> list[rc.Case]:
    rng = random.Random(seed)
    log = (base / "short.log").read_bytes()
    return [
        *rc.carmen_cases(log, rng),
        *rc.bag_cases(rng),
        *rc.eval_cases(rng),
        *rc.g2o_cases(rng),
        *rc.output_cases(),
        *rc.option_cases("short.log", quick),
        *rc.signal_cases(rng, 9 if quick else 30),
        *rc.disk_cases(),
    ]


def report(results: list[Result], load_start: str, wall: float) -> str:
    kinds = list(dict.fromkeys(r.case.kind for r in results))
    rows = []
    for kind in kinds:
        rs = [r for r in results if r.case.kind == kind]
        counts = collections.Counter(r.outcome for r in rs)
        shown = ", ".join(f"{o} {counts[o]}" for o in ("error", "ok", "interrupted", *FAILURES) if counts[o])
        bad = sum(not r.expected for r in rs)
        rows.append([kind, str(len(rs)), shown, str(bad), f"{max(r.seconds for r in rs):.1f}", f"{max(r.rss_mb for r in rs):.0f}"])
    total_bad = [r for r in results if not r.expected]
    text = [
        "# Reliability",
        "",
        "What every class of bad input, option value and fault does to the command line (issue 19). Each case runs "
        "`python -m lidarslam ...` in a child process with a 6 GiB address-space limit and a 60 s time limit; "
        "the outcomes are defined in `benchmarks/reliability.py`, the cases in `benchmarks/reliability_cases.py`. "
        "`error` is exit status 2 with one line `lidarslam: error: ...`; `interrupted` is exit 128 + the signal "
        "with one line; a case is *unexpected* when its outcome is a failure or not one the case allows (e.g. exit 0 on "
        "a file that cannot be a log, or a torn output folder).",
        "",
        _report.provenance(load_start) + f" Wall time {wall:.0f} s.",
        "",
        _report.table(["class", "cases", "outcomes", "unexpected", "slowest s", "peak RSS MiB"], rows),
        "",
        f"{len(results)} cases, {len(total_bad)} unexpected.",
    ]
    if total_bad:
        text += ["", "## Unexpected outcomes", ""]
        text += [f"- {r.case.kind}, {r.case.name}: {r.outcome} ({r.message})" for r in total_bad]
    slow = sorted(results, key=lambda r: -r.seconds)[:5]
    text += ["", "## The slowest cases", ""]
    text += [f"- {r.case.kind}, {r.case.name}: {r.seconds:.1f} s, {r.outcome}" for r in slow]
    text += ["", "## Fuzzing and property tests", "", "<!-- perf:fuzz:begin -->", "<!-- perf:fuzz:end -->"]
    return "\n".join(text) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", help="run only the cases whose class contains this")
    ap.add_argument("--quick", action="store_true", help="fewer option values and signal moments")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=OUT_MD)
    args = ap.parse_args()
    load_start = _report.load()
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="lidarslam-reliability-") as t:
        base = Path(t)
        previous = prepare(base)
        cases = all_cases(base, args.seed, args.quick)
        if args.only:
            cases = [c for c in cases if args.only in c.kind]
        work = base / "cases"
        work.mkdir()
        results: list[Result] = []
        with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
            futures = [pool.submit(run_case, c, base, work, previous) for c in cases]
            for k, f in enumerate(concurrent.futures.as_completed(futures), 1):
                r = f.result()
                results.append(r)
                flag = "" if r.expected else "  <-- UNEXPECTED"
                print(f"[{k}/{len(cases)}] {r.case.kind}: {r.case.name}: {r.outcome} {r.seconds:.1f}s {r.message[:100]}{flag}",
                      flush=True)
    order = {id(c): i for i, c in enumerate(cases)}
    results.sort(key=lambda r: order[id(r.case)])
    old = args.out.read_text() if args.out.exists() else ""
    text = report(results, load_start, time.monotonic() - t0)
    begin, end = _report.markers("fuzz")
    if begin in old and end in old:  # keep the fuzzing section, written by hand from the runs it names
        text = text[: text.index(begin)] + old[old.index(begin) :]
    args.out.write_text(text)
    print(f"wrote {args.out}: {len(results)} cases, {sum(not r.expected for r in results)} unexpected")


if __name__ == "__main__":
    main()
