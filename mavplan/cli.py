"""Entry point of the `mavplan` command.

Each subcommand lives in mavplan/commands/<module>.py and exposes
`register(subparsers)`, which adds its parser and sets `func(args) -> int`.
Errors a user can fix (InputError) become one line on stderr and exit code 2.
Command modules import the planner (numba) only inside the commands that run it, so
`--help`, check, convert, upload and download start quickly; a command that sets
`needs_kernels` first says on stderr when numba has to compile the kernels.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from mission_planner.errors import InputError

# Order is the order of `mavplan --help`.
COMMAND_MODULES = (
    "mavplan.commands.planning",   # scenarios, plan, simulate
    "mavplan.commands.missions",   # convert, check
    "mavplan.commands.transfer",   # upload, download
    "mavplan.commands.link",       # link (fake-link UDP proxy)
    "mavplan.commands.sitl_cmd",   # sitl
    "mavplan.commands.loop",       # replan, demo
    "mavplan.commands.experiment",  # experiment, generate
)


# The commands of the heavy modules, with their one-line help: `mavplan --help` lists them
# without importing their modules (pymavlink's generated dialect, pyproj, numpy); only
# the module of the command being run is imported. tests/mavplan/test_cli_startup.py
# checks that these lines equal the modules' own.
LAZY_COMMANDS: dict[str, dict[str, str]] = {
    "mavplan.commands.planning": {
        "scenarios": "list the bundled scenarios",
        "plan": "plan every UAV from what is known before take-off",
        "simulate": "fly the mission in process and print the paper's Table 2"},
    "mavplan.commands.missions": {
        "convert": "convert a mission between .plan and .waypoints, or to a .geojson / .kml map",
        "check": "validate a mission file for an autopilot"},
    "mavplan.commands.transfer": {
        "upload": "upload a .plan / .waypoints file to a vehicle",
        "download": "download a vehicle's mission to a file"},
    "mavplan.commands.link": {
        "link": "lossy UDP proxy (fake radio link) between two ports"},
    "mavplan.commands.sitl_cmd": {
        "sitl": "run simulated PX4 or ArduCopter vehicles for a scenario"},
    "mavplan.commands.loop": {
        "replan": "the mission-loop daemon: one planning agent per UAV",
        "demo": "fly the whole loop on loopback and print the paper's Table 2"},
    "mavplan.commands.experiment": {
        "experiment": "run a Monte Carlo campaign from a spec",
        "generate": "write one random habitat as a scenario file"},
}


def build_parser(command: str | None = None, everything: bool = False) -> argparse.ArgumentParser:
    """The parser; only the module of `command` (or all, with `everything`) is imported.

    Modules not in LAZY_COMMANDS are always imported.
    """
    parser = argparse.ArgumentParser(
        prog="mavplan",
        description="Plan, upload and re-plan MAVLink missions for a team of UAVs crossing "
                    "a territory whose hostile ground agents are unknown.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more logging (-v INFO, -vv DEBUG)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        lazy = LAZY_COMMANDS.get(name)
        if lazy is not None and not everything and command not in lazy:
            for cmd, text in lazy.items():
                sub.add_parser(cmd, help=text, add_help=False)
            continue
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue  # command group not built yet
            raise
        module.register(sub)
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """The subcommand named in argv (the first word that is not an option)."""
    for arg in argv:
        if arg == "--":
            return None
        if not arg.startswith("-"):
            return arg
    return None


COMPILE_NOTICE = "compiling search kernels, first run only (about 10-20 s)"


def _announce_compile() -> None:
    """numba caches the compiled kernels on disk; without that cache, say why we are slow."""
    from mission_planner.search import kernels_cached

    if not kernels_cached():
        print(f"mavplan: {COMPILE_NOTICE}", file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_of(argv))
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        if getattr(args, "needs_kernels", False):
            _announce_compile()
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"mavplan: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mavplan: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
