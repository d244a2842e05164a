"""``ltvmpc simulate``: one closed-loop run of a scenario."""

from __future__ import annotations

import argparse
from typing import Any

from ..scenario import CONTROLLER_KINDS, load_scenario, parse_assignment
from .common import staged_output, write_json

__all__ = ["register", "run", "scenario_from_args", "add_scenario_arguments"]


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The scenario path and ``--set`` overrides every scenario-driven command takes."""
    parser.add_argument("scenario", nargs="?", default=None,
                        help="scenario TOML file (default: the embedded paper case)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario key with a TOML value, e.g. --set controller.horizon=40 "
                             "(repeatable)")


def scenario_from_args(args: argparse.Namespace, extra: dict[str, Any] | None = None):
    """Load the scenario named by ``args`` with its ``--set`` overrides and ``extra`` on top."""
    overrides: dict[str, Any] = dict(parse_assignment(item) for item in args.overrides)
    overrides.update(extra or {})
    return load_scenario(args.scenario, overrides=overrides)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "simulate",
        help="run one closed-loop simulation and write summary.json, trajectory.csv and figures",
        description="Run one closed-loop simulation of a scenario (default: the paper's case) and write "
                    "DIR/summary.json, DIR/trajectory.csv and DIR/*.png.",
    )
    add_scenario_arguments(p)
    p.add_argument("--controller", choices=CONTROLLER_KINDS, help="override controller.kind")
    p.add_argument("--observer", choices=("none", "known", "hgo"), help="override observer.kind")
    p.add_argument("--duration", type=float, metavar="S", help="override simulation.duration (s)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..plots import plot_runs
    from ..results_io import versions, write_trajectory_csv
    from ..runner import run_scenario

    extra: dict[str, Any] = {}
    if args.controller:
        extra["controller.kind"] = args.controller
    if args.observer:
        extra["observer.kind"] = args.observer
    if args.duration is not None:
        extra["simulation.duration"] = args.duration
    scenario = scenario_from_args(args, extra)
    with staged_output(args.out) as tmp:
        result = run_scenario(scenario)
        summary = result.summary()
        summary["scenario"] = scenario.to_dict()
        summary["versions"] = versions()
        write_json(tmp / "summary.json", summary)
        write_trajectory_csv(result, tmp / "trajectory.csv")
        plot_runs({f"{result.controller} / observer {result.observer}": result}, tmp)
    print(f"wrote {args.out}/summary.json, trajectory.csv and figures "
          f"(final e = {summary['final_state'][result.state_names[0]]:.4g}, iae = {summary['iae']:.4g})")
    return 0
