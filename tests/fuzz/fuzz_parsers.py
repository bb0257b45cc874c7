"""Coverage-guided fuzzing of the parsers with atheris (libFuzzer), one target per run:

    python tests/fuzz/fuzz_parsers.py TARGET [libFuzzer flags, e.g. -max_total_time=600]

TARGET is one of carmen, carmen_gz, tum, relations, g2o, g2o_lines
(tests/fuzz/targets.py; g2o_lines builds g2o lines from the bytes, since the Rust
parser gives no coverage). The seed corpus is tests/fuzz/seeds/TARGET/ (read only:
new inputs go to a fresh folder). A crash (an exception other than the format's
InputError) stops the run and libFuzzer writes the input as crash-<hash>; keep it in
tests/fuzz/regressions/TARGET/ (tests/test_fuzz.py replays every file there).
tests/test_fuzz.py also runs each target for a few seconds."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))

# Only our modules are instrumented: instrumenting numpy and the rest of what the readers
# import took 15 s before the first input, and their coverage is not what is fuzzed.
with atheris.instrument_imports(include=["lidarslam"]):
    import lidarslam.io  # noqa: F401  (the readers, instrumented for coverage)

from targets import TARGETS  # noqa: E402


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in TARGETS:
        print(f"usage: {sys.argv[0]} {{{','.join(TARGETS)}}} [libFuzzer flags]", file=sys.stderr)
        sys.exit(2)
    name = sys.argv[1]
    seeds = Path(__file__).resolve().parent / "seeds" / name
    args = [sys.argv[0], *sys.argv[2:]]
    if not any(not a.startswith("-") for a in sys.argv[2:]):
        # No corpus folder given: a fresh one (libFuzzer writes into the first), then the seeds.
        args += [tempfile.mkdtemp(prefix=f"lidarslam-fuzz-{name}-"), str(seeds)]
    atheris.Setup(args, TARGETS[name])
    atheris.Fuzz()


if __name__ == "__main__":
    main()
