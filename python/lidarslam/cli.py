"""The `lidarslam` command: simulate, run, eval, sweep, demo, config."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import sys
import time
from pathlib import Path
from collections.abc import Callable
from typing import Annotated, Any, Optional

import typer
from rich.console import Console
from rich.table import Table

from lidarslam import interrupt
from lidarslam.config import Config, check_section, dump_config, load_config
from lidarslam.cli_eval import GROUND_TRUTH_ROWS, evaluate_files
from lidarslam.cli_input import Input, check_returns, load_input
from lidarslam.cli_options import ConfigOpt
from lidarslam import cli_progress
from lidarslam.errors import InputError
from lidarslam.output_folder import RUN_FILES, RUN_FILES_IN_ORDER, SIMULATE_FILES, SWEEP_FILES, output_folder

app = typer.Typer(
    name="lidarslam",
    help="Odometry-free 2D lidar SLAM: simulate, run on logs, evaluate, and the study's experiment.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
out_console = Console()
err_console = Console(stderr=True)


def _print_version(value: bool) -> None:
    if value:
        from lidarslam import __version__

        print(f"lidarslam {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_print_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    pass


def _first_line(e: BaseException) -> str:
    return str(e).splitlines()[0] if str(e) else type(e).__name__


def failure(e: BaseException) -> tuple[int, str] | None:
    """The exit status and message of a command that raised ``e``, or None to let it
    through (typer's own exits and usage errors). Bad input (ours, the core's
    ``InputError``, a file that cannot be read): 2; a numerical failure (the core's
    ``NumericalError``): 1; anything else is a bug (the core's ``InternalError``, a Rust
    panic, ours): 1, with a request to report it. Always one line of cause, never a
    traceback."""
    if isinstance(e, typer.Abort):
        return 1, "lidarslam: aborted"
    if isinstance(e, (typer.Exit, SystemExit, GeneratorExit)):
        return None
    if type(e).__module__.split(".")[0] in ("click", "typer"):
        return None
    if isinstance(e, KeyboardInterrupt):
        return interrupt.outcome(e.signum if isinstance(e, interrupt.Interrupted) else None)
    if type(e).__name__ == "PanicException" and interrupt.last_signal is not None:
        # A signal's exception raised inside Python code that the core's glue called
        # (numpy's API look-up) surfaces as a panic: the user asked to stop, so say so.
        return interrupt.outcome(interrupt.last_signal)
    if isinstance(e, (InputError, ValueError, OSError)):
        return 2, f"lidarslam: error: {_first_line(e)}"
    if isinstance(e, ArithmeticError):
        return 1, f"lidarslam: error: {_first_line(e)}"
    return 1, (
        f"lidarslam: internal error ({type(e).__name__}): {_first_line(e)}\n"
        "lidarslam: this is a bug; please report it with the command that caused it"
    )


class _Failed(BaseException):
    """A command failed and said why; ``code`` is its exit status. Not an Exception, so
    that it passes the parser's own handlers (which would turn it into a silent exit)."""

    def __init__(self, code: int):
        self.code = code
        super().__init__(code)


def command(name: str | None = None) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """Registers a subcommand whose failures end in one line on stderr (see `failure`)."""

    def register(f: Callable[..., None]) -> Callable[..., None]:
        @functools.wraps(f)
        def wrapper(*args: Any, **kwargs: Any) -> None:
            try:
                f(*args, **kwargs)
            except BaseException as e:  # noqa: BLE001 - sorted by `failure`
                outcome = failure(e)
                if outcome is None:
                    raise
                print(outcome[1], file=sys.stderr)
                raise _Failed(outcome[0]) from None

        return app.command(name)(wrapper)

    return register




def _progress() -> cli_progress.Progress | cli_progress.LineProgress:
    return cli_progress.progress(err_console, out_console)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _summary(title: str, rows: list[tuple[str, Any, str]]) -> None:
    t = Table(title=title, show_header=True, header_style="bold")
    t.add_column("metric")
    t.add_column("value", justify="right")
    t.add_column("unit")
    for name, value, unit in rows:
        if value is not None:
            t.add_row(name, _fmt(value), unit)
    out_console.print(t)


def _note(text: str) -> None:
    err_console.print(text, highlight=False, markup=False, soft_wrap=True)


def _run_summary(m: dict[str, Any], out: Path) -> None:
    slam = m.get("slam") or {}
    rows = [
        ("matcher", m.get("matcher"), ""),
        ("scans", m.get("scans"), ""),
        ("wall time", m.get("wall_seconds"), "s"),
        ("time per scan (mean)", m.get("ms_per_scan_mean"), "ms"),
        ("time per scan (p95)", m.get("ms_per_scan_p95"), "ms"),
        ("real-time factor", m.get("real_time_factor"), "x"),
        *((label, m.get(key), unit) for label, key, unit in GROUND_TRUTH_ROWS),
        ("pose-graph nodes", slam.get("nodes"), ""),
        ("loop closures", slam.get("loop_closures"), ""),
        *((("times lost", slam.get("lost"), ""),) if slam.get("lost") else ()),
        ("peak memory", m.get("peak_memory_mb"), "MiB"),
    ]
    _summary(f"lidarslam: {out}", rows)
    # What is in the folder now (the whole set replaced the folder's previous one).
    written = [f for f in RUN_FILES_IN_ORDER if (out / f).is_file()]
    out_console.print(f"wrote {out}/: {', '.join(written)}", highlight=False, markup=False, soft_wrap=True)
    for w in m.get("warnings") or []:
        _note(f"lidarslam: warning: {w}")


def _with_sim_options(config: Config, world: str | None, heading: str | None, laps: int | None) -> Config:
    sim = config.sim
    return dataclasses.replace(
        config,
        sim=dataclasses.replace(
            sim, world=world or sim.world, heading=heading or sim.heading, laps=laps if laps is not None else sim.laps
        ),
    )


@command()
def simulate(
    world: Annotated[Optional[str], typer.Option(help="World: room (default), corridor or office.")] = None,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("lidarslam-sim"),
    seed: Annotated[int, typer.Option(help="Seed of the range noise and dropout.")] = 0,
    heading: Annotated[Optional[str], typer.Option(help="fixed (holonomic, the study's robot) or follow (turns).")] = None,
    laps: Annotated[Optional[int], typer.Option(help="Times the world's closed path is driven.")] = None,
    config: ConfigOpt = None,
) -> None:
    """Simulate a robot driving a world: writes OUT/scans.log (CARMEN) and OUT/ground_truth.tum."""
    from lidarslam.io import write_carmen, write_tum
    from lidarslam.sim import simulate as run_sim

    _check_seed(seed)
    cfg = _with_sim_options(load_config(config), world, heading, laps)
    t0 = time.perf_counter()
    with output_folder(out, "simulate", SIMULATE_FILES) as folder:
        with err_console.status("ray casting"):
            sim = run_sim(cfg, seed)
        for s in sim.scans:  # CARMEN: no return is written as the maximum range
            s.ranges = s.ranges.copy()
            s.ranges[~s.valid()] = s.range_max
        write_carmen(folder / "scans.log", sim.scans, sim.ground_truth)
        write_tum(folder / "ground_truth.tum", sim.ground_truth)
    _summary(
        f"lidarslam simulate: {out}",
        [
            ("world", cfg.sim.world, ""),
            ("scans", len(sim.scans), ""),
            ("beams per scan", cfg.lidar.beams, ""),
            ("duration", float(sim.ground_truth.timestamps[-1]), "s"),
            ("wall time", time.perf_counter() - t0, "s"),
        ],
    )


SEED_MAX = 2**63 - 1


def _check_seed(seed: int) -> None:
    if not 0 <= seed <= SEED_MAX:
        raise InputError(f"--seed must be within [0, {SEED_MAX}], got {seed}")


def _run_matcher(
    inp: Input,
    matcher: str,
    cfg: Config,
    label: str,
    odometry: bool = False,
    resume: Any = None,
    save_state: bool = False,
    view: Any = None,
):
    from lidarslam.pipeline import MATCHERS, READ_AHEAD_SCANS, map_range, run_slam, track

    if matcher not in MATCHERS:
        raise InputError(f"unknown matcher {matcher!r} (known: {', '.join(MATCHERS)})")
    if matcher != "slam" and (resume is not None or save_state or view is not None):
        raise InputError("--resume, --save-state and --viz work with the slam matcher only")
    with _progress() as progress:
        task = progress.add_task(label, total=inp.count)
        update = lambda k: progress.update(task, completed=k)  # noqa: E731
        if matcher == "slam":
            # Reading overlaps tracking, and the returns for the map are kept (no second
            # pass over the input when the map is built).
            return run_slam(
                inp.scans,
                cfg,
                laser_offset=inp.laser_offset,
                progress=update,
                odometry=odometry,
                read_ahead_scans=READ_AHEAD_SCANS,
                map_range=map_range(cfg, "slam"),
                resume=resume,
                save_state=save_state,
                view=view,
            )
        if odometry:
            raise InputError("--odometry works with the slam matcher only")
        return track(list(inp.scans), matcher, cfg, progress=update)


@command()
def run(
    input: Annotated[Path, typer.Argument(help="A ROS1/ROS2 bag, a CARMEN log (.log/.clf, optionally .gz) or a `simulate` folder.")],
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("lidarslam-out"),
    matcher: Annotated[Optional[str], typer.Option(help="slam (default: full SLAM), pattern or study-icp.")] = None,
    topic: Annotated[Optional[str], typer.Option(help="LaserScan topic of a bag (default: the only one).")] = None,
    laser_offset: Annotated[Optional[str], typer.Option(help="Laser pose on the robot, x,y,yaw (default: the bag's tf_static, else 0,0,0).")] = None,
    odometry: Annotated[bool, typer.Option("--odometry", help="Predict each scan's motion from the log's odometry (default: ignored).")] = False,
    angle_convention: Annotated[
        Optional[str],
        typer.Option(
            help="Beam angles. Bags: message (default, the LaserScan's) or carmen (1 deg / 0.5 deg steps for 180/181 and "
            "360/361 beams, for bags converted from CARMEN logs). CARMEN logs' FLASER lines: carmen (default) or uniform (pi/(n-1))."
        ),
    ] = None,
    strict: Annotated[bool, typer.Option("--strict", help="Refuse a log's unreadable lines (default: skip and count them).")] = False,
    save_state: Annotated[
        Optional[Path], typer.Option("--save-state", help="Also save the SLAM system to this file, for --resume.")
    ] = None,
    resume: Annotated[
        Optional[Path],
        typer.Option(
            "--resume",
            help="Go on with the system saved by --save-state: INPUT extends its map (loops close against the saved "
            "submaps); the outputs hold both logs.",
        ),
    ] = None,
    viz: Annotated[bool, typer.Option("--viz", help="Show the run live in a rerun viewer (needs lidarslam[viz]).")] = False,
    viz_save: Annotated[
        Optional[Path], typer.Option("--viz-save", help="Record the live view to this .rrd file instead (rerun FILE.rrd opens it).")
    ] = None,
    config: ConfigOpt = None,
) -> None:
    """Run SLAM on a log: writes trajectory.tum, map.pgm/.yaml/.png, graph.g2o (slam) and metrics.json into OUT."""
    from lidarslam.io.skipped import Skipped
    from lidarslam.outputs import write_outputs
    from lidarslam.saved_state import resume as resume_state
    from lidarslam.saved_state import check_state_path, write_state
    from lidarslam.viz import open_view

    cfg = load_config(config)
    matcher = matcher or cfg.run.matcher
    skipped = Skipped(strict=strict)
    if save_state is not None:
        check_state_path(save_state)
    with output_folder(out, "run", RUN_FILES) as folder, contextlib.ExitStack() as stack:
        view = open_view(viz, viz_save, stack)
        saved = resume_state(resume, cfg) if resume is not None else None
        if saved is not None:
            cfg = saved.config  # the saved [slam] options, on the Python side too
        inp = load_input(input, topic, laser_offset, odometry, angle_convention, skipped, note=_note)
        result = _run_matcher(inp, matcher, cfg, matcher, odometry, saved, save_state is not None, view)
        check_returns(result, inp.source)
        extra: dict[str, Any] = {"input": inp.source, "skipped_lines": skipped.count}
        if resume is not None:
            extra["resumed"] = {"state": str(resume), "scans": result.resumed_scans}
        if skipped.summary():
            extra["warnings"] = [skipped.summary()]
        with err_console.status("writing the map"):
            m = write_outputs(
                folder, result, inp.scans, cfg, ground_truth=inp.ground_truth, extra=extra, laser_offset=inp.laser_offset
            )
        if view is not None:
            from lidarslam.occupancy_map import OccupancyMap

            view.map(OccupancyMap.load(folder / "map.yaml").occupied_points())
    # After the outputs are in place: a state that cannot be written loses nothing else.
    if save_state is not None and result.state is not None:
        write_state(save_state, result.state)
    _run_summary(m, out)
    if save_state is not None:
        out_console.print(f"saved the system to {save_state} (`lidarslam run --resume {save_state} NEXT_LOG` goes on with it)", highlight=False, markup=False, soft_wrap=True)


@command("eval")
def eval_(
    traj: Annotated[Path, typer.Argument(help="Estimated trajectory (TUM).")],
    ground_truth: Annotated[Optional[Path], typer.Option("--ground-truth", help="Ground truth trajectory (TUM).")] = None,
    relations: Annotated[Optional[Path], typer.Option(help="Relations file (Kümmerle et al. 2009).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    max_dt: Annotated[Optional[float], typer.Option(help="Largest time gap when matching poses, s.")] = None,
    frame: Annotated[
        str,
        typer.Option(help="Score the robot base's poses (base, as `run` writes them) or the laser's (laser: the offset "
                     "the run recorded in its metrics.json, or --laser-offset)."),
    ] = "base",
    laser_offset: Annotated[Optional[str], typer.Option(help="The laser's pose on the robot, x,y,yaw, for --frame laser.")] = None,
    align: Annotated[
        str,
        typer.Option(help="With --ground-truth: first (the first poses made to coincide, as evo's --align_origin), "
                     "se2 (least-squares rigid fit, as evo's --align) or none."),
    ] = "first",
) -> None:
    """Evaluate a trajectory against ground truth (ATE, ΔE, RPE) or relations (Kümmerle et al. 2009's metric)."""
    from lidarslam.outputs import _finite

    m, rows = evaluate_files(
        traj, ground_truth, relations, max_dt=max_dt, frame=frame, laser_offset=laser_offset, align=align
    )
    if json_out:
        print(json.dumps(_finite(m)))
    else:
        _summary(f"lidarslam eval: {traj}", [(label, m.get(k), u) for label, k, u in rows])


@command()
def sweep(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("lidarslam-sweep"),
    resolutions: Annotated[Optional[str], typer.Option(help="Comma-separated cells per metre (default 50,100,...,500).")] = None,
    seed: Annotated[int, typer.Option(help="Simulation seed.")] = 0,
    config: ConfigOpt = None,
) -> None:
    """The study's experiment: both algorithms over resolutions; sweep.csv and its two figures."""
    from lidarslam.plot import plot_sweep, require_matplotlib
    from lidarslam.sweep import run_sweep, scans_per_sweep, write_sweep_csv

    require_matplotlib()  # the figures come last: fail now, not after the sweep
    cfg = load_config(config)
    if resolutions:
        try:
            values = [float(v) for v in resolutions.split(",") if v.strip()]
        except ValueError:
            raise InputError(f"--resolutions must be comma-separated numbers, got {resolutions!r}") from None
        cfg = dataclasses.replace(cfg, sweep=dataclasses.replace(cfg.sweep, cells_per_m=values))
        try:
            check_section("sweep", cfg.sweep)
        except ValueError as e:
            raise InputError(f"--resolutions: {e}") from None
    _check_seed(seed)
    with output_folder(out, "sweep", SWEEP_FILES) as folder:
        with _progress() as progress:
            task = progress.add_task("sweep", total=scans_per_sweep(cfg))
            rows = run_sweep(cfg, seed=seed, on_scan=lambda: progress.advance(task))
        write_sweep_csv(folder / "sweep.csv", rows)
        plot_sweep(rows, folder)
    t = Table(title=f"lidarslam sweep: {out}", header_style="bold")
    for c in ("resolution", "algorithm", "ΔE (m)", "ATE (m)", "ms/scan", "lost"):
        t.add_column(c, justify="right")
    for r in rows:
        t.add_row(f"{r['resolution']:g}", r["algorithm"], f"{r['delta_e']:.4f}", f"{r['ate_rmse']:.4f}",
                  f"{r['ms_per_scan']:.3f}", str(r["lost"]))
    out_console.print(t)


@command()
def demo(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("lidarslam-demo"),
    seed: Annotated[int, typer.Option(help="Simulation seed.")] = 0,
    config: ConfigOpt = None,
) -> None:
    """Simulate the demo world (the office: turns and loops), run SLAM on it and evaluate: all outputs of `run`, plus ground truth."""
    from lidarslam.outputs import write_outputs
    from lidarslam.sim import simulate as run_sim

    _check_seed(seed)
    cfg = load_config(config)
    d = cfg.demo
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, world=d.world, heading=d.heading, laps=d.laps))
    with output_folder(out, "demo", RUN_FILES) as folder:
        with err_console.status(f"simulating the {d.world} world"):
            sim = run_sim(cfg, seed)
        inp = Input(sim.scans, sim.ground_truth, "simulation", (0.0, 0.0, 0.0), len(sim.scans))
        result = _run_matcher(inp, cfg.run.matcher, cfg, cfg.run.matcher)
        m = write_outputs(
            folder, result, sim.scans, cfg, ground_truth=sim.ground_truth, extra={"world": cfg.sim.world, "seed": seed}
        )
    _run_summary(m, out)


@command()
def optimize(
    graph: Annotated[Path, typer.Argument(help="A 2D pose graph in g2o format (VERTEX_SE2 / EDGE_SE2; edges only is fine).")],
    out: Annotated[Optional[Path], typer.Option(help="Write the optimized graph here (g2o).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    iterations: Annotated[int, typer.Option(help="Largest number of iterations (Cholesky factorizations).")] = 100,
    strict: Annotated[bool, typer.Option("--strict", help="Refuse lines with unknown tags (default: skip and count them).")] = False,
    method: Annotated[
        str, typer.Option(help="Step rule: dogleg (Powell's, in a trust region) or levenberg-marquardt.")
    ] = "dogleg",
) -> None:
    """Optimize a pose graph (SE(2), first vertex fixed; dogleg or Levenberg-Marquardt)."""
    from lidarslam import _core
    from lidarslam.io._files import atomic_write, check_output_file, read_text

    if not 0 <= iterations <= 1_000_000:
        raise InputError(f"--iterations must be within [0, 1000000], got {iterations}")
    if method not in ("dogleg", "levenberg-marquardt"):
        raise InputError(f"--method must be dogleg or levenberg-marquardt, got {method!r}")
    if out is not None:
        check_output_file(out)
    text = read_text(graph)
    try:
        optimized, report = _core.optimize_g2o(text, iterations, strict, method)
    except ValueError as e:
        raise InputError(str(e), graph) from None
    except _core.NumericalError as e:
        raise _core.NumericalError(f"{graph}: {e}") from None
    skipped, first = report["skipped_lines"], report["first_skipped"]
    keys = ("vertices", "edges", "initial_chi2", "final_chi2", "iterations", "converged", "seconds", "skipped_lines")
    report = {k: report[k] for k in keys}
    if out is not None:
        with atomic_write(out) as f:
            f.write(optimized)
    if json_out:
        print(json.dumps(report))
    else:
        _summary(f"lidarslam optimize: {graph}", [(k, v, "") for k, v in report.items()])
    if skipped:
        lines = "line" if skipped == 1 else "lines"
        err_console.print(
            f"lidarslam: warning: {graph}: skipped {skipped} {lines} with unknown tags (first: {first}); "
            "--strict makes this an error",
            highlight=False, markup=False, soft_wrap=True,
        )


@command("config")
def config_cmd(config: ConfigOpt = None) -> None:
    """Print the effective configuration as TOML (the defaults, overridden by --config)."""
    print(dump_config(load_config(config)), end="")


def _usage_error(e: BaseException) -> tuple[int, str] | None:
    """A usage error of the command-line parser (a bad or missing option or argument):
    its exit status and one line naming the command's help, or the help itself when no
    command was given. None for anything else."""
    if not (hasattr(e, "format_message") and hasattr(e, "exit_code")):
        return None
    ctx = getattr(e, "ctx", None)
    if type(e).__name__ == "NoArgsIsHelpError":
        return 0, e.format_message().rstrip("\n")
    message = " ".join(e.format_message().split())
    where = f" (see `{ctx.command_path} --help`)" if ctx is not None else ""
    return e.exit_code, f"lidarslam: error: {message}{where}"


def main(argv: list[str] | None = None) -> int:
    """Runs the command line; returns the exit status (bad input: 2, with a one-line message)."""
    try:
        code = app(args=argv, prog_name="lidarslam", standalone_mode=False)
    except _Failed as e:
        return e.code
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    except BaseException as e:  # noqa: BLE001 - the parser's errors, outside any command
        outcome = _usage_error(e) or failure(e)
        if outcome is None:
            raise
        print(outcome[1], file=sys.stderr if outcome[0] else sys.stdout)
        return outcome[0]
    if code == 130:  # the parser turns a signal while it parses into a silent exit 130
        status, message = interrupt.outcome(interrupt.last_signal)
        print(message, file=sys.stderr)
        return status
    return code if isinstance(code, int) else 0


# Commands in modules of their own (they use the helpers above).
from lidarslam.cli_localize import localize as _localize  # noqa: E402

command("localize")(_localize)


if __name__ == "__main__":  # `python -m lidarslam.cli`, as `python -m lidarslam`
    from lidarslam._entry import entry

    entry()
