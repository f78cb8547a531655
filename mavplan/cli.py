"""Entry point of the `mavplan` command.

Each subcommand lives in mavplan/commands/<module>.py and exposes
`register(subparsers)`, which adds its parser and sets `func(args) -> int`.
Errors a user can fix (InputError) become one line on stderr and exit code 2.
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
    "mavplan.commands.experiment", # experiment, generate
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mavplan",
        description="Plan, upload and re-plan MAVLink missions for a team of UAVs crossing "
                    "a territory whose hostile ground agents are unknown.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more logging (-v INFO, -vv DEBUG)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue  # command group not built yet
            raise
        module.register(sub)
    return parser




def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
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
