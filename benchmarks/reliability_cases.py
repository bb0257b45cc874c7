"""The cases of benchmarks/reliability.py: every class of bad input, option value and
fault, each a command line run in its own folder. Generated from a seed, so a rerun
tries the same cases."""

from __future__ import annotations

import gzip
import math
import random
import signal
import sys
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Case:
    """One command line. ``setup(folder)`` writes its input files; ``args`` may name
    them through ``{d}`` (the case's folder). ``expect``: which outcomes are right
    (see reliability.OUTCOMES); ``signal_after``: send this signal after so many seconds
    of the run; ``file_size``: a file-size limit (a full disk); ``check(folder)``: a last
    check of what the run left (an error message, or None)."""

    kind: str
    name: str
    args: list[str]
    setup: Callable[[Path], None] = lambda d: None
    expect: tuple[str, ...] = ("error", "ok")
    signal_after: tuple[int, float] | None = None
    file_size: int | None = None
    check: Callable[[Path], str | None] | None = None
    stdin: bytes | None = None
    tags: dict = field(default_factory=dict)


def _write(name: str, data: bytes | str) -> Callable[[Path], None]:
    def setup(d: Path) -> None:
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data.encode("utf-8", "surrogateescape") if isinstance(data, str) else data)

    return setup


def _flip(data: bytes, rng: random.Random, n: int) -> bytes:
    b = bytearray(data)
    for _ in range(n):
        i = rng.randrange(len(b))
        b[i] = rng.randrange(256)
    return bytes(b)


def carmen_cases(log: bytes, rng: random.Random) -> list[Case]:
    """Bad CARMEN logs, through `lidarslam run`."""
    text = log.decode()
    lines = text.splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("FLASER"))

    def run(name: str, data: bytes | str, fname: str = "in.log", extra: list[str] | None = None, expect=("error", "ok")) -> Case:
        return Case("CARMEN logs", name, ["run", "{d}/" + fname, "--out", "{d}/out", *(extra or [])], _write(fname, data), expect)

    def edit_flaser(fn: Callable[[list[str]], list[str]]) -> str:
        out = []
        for line in lines:
            if line.startswith("FLASER"):
                line = " ".join(fn(line.split()))
            out.append(line)
        return "\n".join(out) + "\n"

    def all_ranges(v: str) -> Callable[[list[str]], list[str]]:
        return lambda f: f[:2] + [v] * int(f[1]) + f[2 + int(f[1]) :]

    cases = [run("empty file", b"", expect=("error",)), run("comments only", "# nothing\n# here\n", expect=("error",))]
    cases += [run(f"random bytes {k}", rng.randbytes(rng.randrange(1, 4000)), expect=("error",)) for k in range(40)]
    cases += [run(f"random text {k}", "".join(rng.choice("FLASER 0123456789.-+e nan\n\t") for _ in range(2000))) for k in range(20)]
    size = len(log)
    cases += [run(f"truncated at {k}/20", log[: size * k // 20]) for k in range(1, 20)]
    gz = gzip.compress(log)
    cases += [run(f"cut gzip at {k}/10", gz[: len(gz) * k // 10], "in.log.gz", expect=("error",)) for k in range(1, 10)]
    cases += [run(f"gzip with flipped bytes {k}", _flip(gz, rng, 3), "in.log.gz") for k in range(10)]
    cases += [run(f"flipped bytes {k}", _flip(log, rng, rng.randrange(1, 30))) for k in range(40)]
    for v in ("nan", "-1", "1e9", "3.5", "x", "inf", ""):
        bad = lines[:first] + [" ".join(["FLASER", v, *lines[first].split()[2:]])] + lines[first + 1 :]
        cases.append(run(f"beam count {v!r}", "\n".join(bad) + "\n", expect=("error",)))
    for k in range(10):
        bad = list(lines)
        i = rng.randrange(first, len(bad))
        bad.insert(i, rng.choice(["FLASER", "FLASER 3 1 2", "}}}garbage", "\x00\x00FLASER", "RAWLASER1 0 0", "ODOM x y"]))
        cases.append(run(f"garbage line {k}", "\n".join(bad) + "\n"))
    for v in ("nan", "0", "12.0"):
        cases.append(run(f"every range {v}", edit_flaser(all_ranges(v)), expect=("error",)))
    cases.append(run("every scan FLASER 0", edit_flaser(lambda f: ["FLASER", "0", *f[2 + int(f[1]) :]]), expect=("error",)))
    for key, v in (("range_max", "-1"), ("angle_increment", "nan"), ("angle_increment", "0"), ("angle_min", "inf")):
        hdr = [" ".join(i if not i.startswith(key + "=") else f"{key}={v}" for i in line.split())
               if line.startswith("# lidarslam FLASER") else line for line in lines]
        cases.append(run(f"header {key}={v}", "\n".join(hdr) + "\n", expect=("error",)))
    cases.append(run("every stamp 0", edit_flaser(lambda f: f[:-3] + ["0", f[-2], "0"]), expect=("ok",)))
    cases.append(run("a line with NUL bytes", "\n".join(lines[: first + 3] + ["\x00" * 8 + lines[first + 3]] + lines[first + 4 :]) + "\n", expect=("ok",)))
    cases.append(run("a line with NUL bytes, --strict", "\n".join(lines[: first + 3] + ["\x00" * 8 + lines[first + 3]] + lines[first + 4 :]) + "\n", extra=["--strict"], expect=("error",)))
    cases.append(run("--topic on a CARMEN log", log, extra=["--topic", "/scan"], expect=("error",)))
    cases.append(run("RAWLASER resolution 0", "RAWLASER1 0 -1.5 0.0 0.0 30.0 0.01 0 3 1.0 2.0 3.0 0 50.5 host 50.6\n", expect=("error",)))
    cases.append(run("not UTF-8", b"\xff\xfe" + log, expect=("error",)))
    cases.append(run("a folder without scans.log", b"", "sub/x.txt", expect=("error",)))
    cases[-1].args = ["run", "{d}/sub", "--out", "{d}/out"]
    return cases


def bag_cases(rng: random.Random) -> list[Case]:
    """Bad ROS bags (from the tests' tiny bags), through `lidarslam run`."""
    sys.path.insert(0, str(ROOT / "tests"))
    import tempfile

    import tiny_bags

    with tempfile.TemporaryDirectory() as t:
        good = tiny_bags.write_ros1(Path(t) / "good.bag").read_bytes()
        two = tiny_bags.write_ros1(Path(t) / "two.bag", extra_scan_topic="/scan_rear").read_bytes()
        saved = tiny_bags.SCANS
        tiny_bags.SCANS = [{**s, "inc": 0.0} for s in saved]
        inc0 = tiny_bags.write_ros1(Path(t) / "inc0.bag").read_bytes()
        tiny_bags.SCANS = [{**s, "inc": math.nan} for s in saved]
        incnan = tiny_bags.write_ros1(Path(t) / "incnan.bag").read_bytes()
        tiny_bags.SCANS = saved

    def run(name: str, data: bytes, extra: list[str] | None = None, expect=("error", "ok")) -> Case:
        return Case("ROS bags", name, ["run", "{d}/in.bag", "--out", "{d}/out", *(extra or [])], _write("in.bag", data), expect)

    cases = [run("the tiny bag", good, expect=("ok",)), run("empty file", b"", expect=("error",))]
    cases += [run(f"truncated at {k}/20", good[: len(good) * k // 20], expect=("error",)) for k in range(1, 20)]
    cases += [run(f"flipped bytes {k}", _flip(good, rng, rng.randrange(1, 20))) for k in range(40)]
    cases += [run(f"random bytes {k}", rng.randbytes(rng.randrange(1, 3000)), expect=("error",)) for k in range(10)]
    cases.append(run("wrong --topic", good, ["--topic", "/nope"], expect=("error",)))
    cases.append(run("two scan topics", two, expect=("error",)))
    cases.append(run("two scan topics, --topic", two, ["--topic", "/scan_rear"], expect=("ok",)))
    cases.append(run("angle_increment 0", inc0, expect=("error",)))
    cases.append(run("angle_increment nan", incnan, expect=("error",)))
    cases.append(run("--odometry without odometry", tiny_bags.ROS1_NO_ODOM if hasattr(tiny_bags, "ROS1_NO_ODOM") else good,
                     ["--odometry"], expect=("ok", "error")))
    return cases


TUM = "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 2 0 0 0 0 0 1\n"


def eval_cases(rng: random.Random) -> list[Case]:
    """Bad trajectories and relations, through `lidarslam eval`."""
    bad_tum = {
        "empty": "", "comments only": "# x\n", "seven fields": "0 0 0 0 0 0 1\n", "not a number": "0 a 0 0 0 0 0 1\n",
        "nan": "0 nan 0 0 0 0 0 1\n", "zero quaternion": "0 0 0 0 0 0 0 0\n", "inf stamp": "inf 0 0 0 0 0 0 1\n",
        "every stamp equal": "0 0 0 0 0 0 0 1\n0 1 0 0 0 0 0 1\n0 2 0 0 0 0 0 1\n", "binary": "\x00\xff\x10",
    }
    cases = []
    for name, text in bad_tum.items():
        expect = ("error",)
        cases.append(Case("trajectories (eval)", f"estimate: {name}", ["eval", "{d}/e.tum", "--ground-truth", "{d}/g.tum"],
                          lambda d, t=text: (_write("e.tum", t)(d), _write("g.tum", TUM)(d)), expect))
        cases.append(Case("trajectories (eval)", f"ground truth: {name}", ["eval", "{d}/e.tum", "--ground-truth", "{d}/g.tum"],
                          lambda d, t=text: (_write("e.tum", TUM)(d), _write("g.tum", t)(d)), expect))
    cases += [Case("trajectories (eval)", f"random text {k}", ["eval", "{d}/e.tum", "--ground-truth", "{d}/e.tum"],
                   _write("e.tum", "".join(rng.choice("0123456789. -e\nnan#") for _ in range(600)))) for k in range(20)]
    for v in ("-1", "nan", "inf", "abc"):
        cases.append(Case("trajectories (eval)", f"--max-dt {v}", ["eval", "{d}/e.tum", "--ground-truth", "{d}/e.tum", "--max-dt", v],
                          _write("e.tum", TUM), ("error",) if v != "inf" else ("ok",)))
    bad_rel = {"empty": "", "seven fields": "0 1 0 0 0 0 0\n", "nan": "0 1 nan 0 0 0 0 0\n", "words": "a b c d e f g h\n"}
    for name, text in bad_rel.items():
        cases.append(Case("relations (eval)", name, ["eval", "{d}/e.tum", "--relations", "{d}/r.rel"],
                          lambda d, t=text: (_write("e.tum", TUM)(d), _write("r.rel", t)(d)), ("error",)))
    cases += [Case("relations (eval)", f"random text {k}", ["eval", "{d}/e.tum", "--relations", "{d}/r.rel"],
                   lambda d, k=k: (_write("e.tum", TUM)(d), _write("r.rel", "".join(random.Random(k).choice("0123456789. -\nnan") for _ in range(500)))(d)))
              for k in range(15)]
    return cases


G2O = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_SE2 2 2 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 1 2 1 0 0 1 0 0 1 0 1\n"


def g2o_cases(rng: random.Random) -> list[Case]:
    """Bad pose graphs and arguments, through `lidarslam optimize`."""
    named = {
        "empty": ("", ("error",)), "comments only": ("# a\n# b\n", ("error",)),
        "3D only": ("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nEDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1" + " 1" * 21 + "\n", ("error",)),
        "unknown tags only": ("FOO 1 2 3\nBAR\n", ("error",)),
        "unknown tag among lines": (G2O + "FOO 1 2\n", ("ok",)),
        "unknown tag, --strict": (G2O + "FOO 1 2\n", ("error",)),
        "self-loop edge": (G2O + "EDGE_SE2 1 1 0 0 0 1 0 0 1 0 1\n", ("error",)),
        "nan measurement": (G2O.replace("EDGE_SE2 0 1 1", "EDGE_SE2 0 1 nan"), ("error",)),
        "negative information": (G2O.replace("1 0 0 1 0 1\n", "-1 0 0 1 0 1\n", 1), ("error", "ok")),
        "huge vertex id": ("VERTEX_SE2 99999999999999999999 0 0 0\n", ("error",)),
        "edge to a missing vertex": (G2O + "EDGE_SE2 1 7 1 0 0 1 0 0 1 0 1\n", ("error", "ok")),
    }
    cases = []
    for name, (text, expect) in named.items():
        extra = ["--strict"] if "--strict" in name else []
        cases.append(Case("pose graphs (optimize)", name, ["optimize", "{d}/g.g2o", *extra], _write("g.g2o", text), expect))
    cases += [Case("pose graphs (optimize)", f"truncated at {k}/10", ["optimize", "{d}/g.g2o"], _write("g.g2o", G2O[: len(G2O) * k // 10]))
              for k in range(1, 10)]
    cases += [Case("pose graphs (optimize)", f"flipped bytes {k}", ["optimize", "{d}/g.g2o"], _write("g.g2o", _flip(G2O.encode(), rng, 4)))
              for k in range(20)]
    for v in ("-5", "abc", "10000000", "1e3"):
        cases.append(Case("pose graphs (optimize)", f"--iterations {v}", ["optimize", "{d}/g.g2o", "--iterations", v], _write("g.g2o", G2O), ("error",)))
    return cases


def _config_keys() -> list[tuple[tuple[str, ...], object]]:
    sys.path.insert(0, str(ROOT / "python"))
    from lidarslam.config import Config, dump_config

    out: list[tuple[tuple[str, ...], object]] = []

    def walk(t: dict, path: tuple[str, ...]) -> None:
        for k, v in t.items():
            if isinstance(v, dict):
                walk(v, path + (k,))
            else:
                out.append((path + (k,), v))

    walk(tomllib.loads(dump_config(Config())), ())
    return out


def _extremes(default: object) -> list[str]:
    if isinstance(default, bool):
        return ["7", '"yes"']
    if isinstance(default, (int, float)):
        return ["-1", "0", "1e12", "nan", "inf", "1000000000000"]
    if isinstance(default, str):
        return ['"bogus"', "3"]
    if isinstance(default, list):
        return ["[]", "[nan]", "[1e12]", '["x"]']
    return ["{}"]


def option_cases(log_name: str, quick: bool) -> list[Case]:
    """Every option at extreme values: refused up front, or a run that stays bounded."""
    cases = []
    for key, default in _config_keys():
        section = key[0]
        if section in ("sim", "lidar"):
            cmd = ["simulate", "--out", "{d}/out"]
        elif section == "demo":
            cmd = ["demo", "--out", "{d}/out"]
        elif section == "sweep":
            cmd = ["sweep", "--out", "{d}/out"] + ([] if key[-1] == "cells_per_m" else ["--resolutions", "50"])
        elif section == "pattern":
            cmd = ["run", "{d}/" + log_name, "--matcher", "pattern", "--out", "{d}/out"]
        elif section == "study_icp":
            cmd = ["run", "{d}/" + log_name, "--matcher", "study-icp", "--out", "{d}/out"]
        else:
            cmd = ["run", "{d}/" + log_name, "--out", "{d}/out"]
        values = _extremes(default)
        if quick:
            values = values[:2]
        for v in values:
            toml = f"[{'.'.join(key[:-1])}]\n{key[-1]} = {v}\n"
            cases.append(Case("option values", f"[{'.'.join(key[:-1])}] {key[-1]} = {v}", [*cmd, "--config", "{d}/c.toml"],
                              _write("c.toml", toml), ("error", "ok"), tags={"needs_log": cmd[0] == "run"}))
    return cases


def signal_cases(rng: random.Random, n: int) -> list[Case]:
    """Signals at random moments of a run into a folder that holds a complete earlier run."""
    cases = []
    for k in range(n):
        sig = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)[k % 3]
        delay = rng.uniform(0.0, 4.0)
        cases.append(Case("signals during a run", f"{signal.Signals(sig).name} after {delay:.2f} s", ["run", "{d}/sim", "--out", "{d}/out"],
                          expect=("interrupted", "ok"), signal_after=(sig, delay), tags={"previous": True}))
    return cases


def disk_cases() -> list[Case]:
    """A full disk: a file-size limit at sizes from below the smallest output to above the map."""
    return [Case("full disk (file-size limit)", f"limit {size} bytes", ["run", "{d}/sim", "--out", "{d}/out"],
                 expect=("error", "ok"), file_size=size, tags={"previous": True})
            for size in (0, 512, 4096, 20_000, 60_000, 150_000, 400_000, 1_000_000, 4_000_000)]


def output_cases() -> list[Case]:
    """Bad output paths: refused before any work."""
    def mk(kind: str) -> Callable[[Path], None]:
        def setup(d: Path) -> None:
            if kind == "file":
                (d / "out").write_text("x")
            elif kind == "dangling":
                (d / "out").symlink_to(d / "nowhere")
            elif kind == "foreign":
                (d / "out").mkdir()
                (d / "out" / "notes.txt").write_text("mine")
        return setup

    cases = [Case("output paths", f"--out is {k}", ["run", "{d}/sim", "--out", "{d}/out"], mk(k), ("error",))
             for k in ("file", "dangling", "foreign")]
    cases.append(Case("output paths", '--out ""', ["run", "{d}/sim", "--out", ""], expect=("error",)))
    cases.append(Case("output paths", "--out in a new nested folder", ["run", "{d}/sim", "--out", "{d}/a/b/c"], expect=("ok",)))
    cases.append(Case("output paths", "optimize --out a folder", ["optimize", "{d}/g.g2o", "--out", "{d}"], _write("g.g2o", G2O), ("error",)))
    cases.append(Case("output paths", "optimize --out in a missing folder", ["optimize", "{d}/g.g2o", "--out", "{d}/no/g.g2o"], _write("g.g2o", G2O), ("error",)))
    cases.append(Case("output paths", "simulate into a run's folder", ["simulate", "--out", "{d}/out"], expect=("error",),
                      tags={"previous": True}))
    return cases
