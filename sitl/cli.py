"""Command line of the SITL fleet: `mavplan sitl SCENARIO ...` and `python -m sitl SCENARIO ...`.

Prints one line per vehicle with its ports, then a compact live status (one updating line
on a terminal, a line every few seconds otherwise). SIGINT and SIGTERM stop it cleanly:
the loop ends, every socket is closed and the exit code is 0.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from pathlib import Path
from types import FrameType
from typing import Any

from mavlink_bridge.link import add_link_arguments, link_config_from_args
from mavlink_bridge.signing import load_key
from mission_planner.errors import InputError
from mission_planner.scenario import load_scenario
from sitl.fleet import (
    GCS_BASE_PORT,
    GCS_PORT,
    HOST,
    LOCAL_BASE_PORT,
    REMOTE_OFFSET,
    Fleet,
    FleetOptions,
)
from sitl.flight_models import MODELS
from sitl.personality import AUTOPILOT_NAMES

RETRY_TIMERS = {"adaptive": True, "px4": False}
"""--retry: name -> FleetOptions.adaptive_retry."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", metavar="SCENARIO", help="bundled name or path to a .toml file")
    p.add_argument("--speedup", type=float, default=1.0, metavar="X",
                   help="simulated time runs at X times real time (default 1)")
    p.add_argument("--lockstep", action="store_true",
                   help="hold simulated time at every event until each vehicle's planning "
                        "agent acknowledges it (TUNNEL lockstep, docs/protocol.md); "
                        "otherwise as fast as possible, --speedup is ignored")
    p.add_argument("--model", choices=MODELS, default="ideal",
                   help="flight model (default ideal: docs/model.md#timing timing)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--base-port", type=int, default=LOCAL_BASE_PORT, metavar="P",
                   help=f"vehicle i binds 127.0.0.1:P+i and sends to P{REMOTE_OFFSET}+i "
                        f"(default {LOCAL_BASE_PORT}: PX4's 14580+i -> 14540+i)")
    p.add_argument("--remote-base-port", type=int, default=None, metavar="Q",
                   help="send to Q+i instead of P-40+i")
    p.add_argument("--gcs-link", action="store_true",
                   help="also open PX4's GCS link per vehicle: bind 127.0.0.1:G+i, send to "
                        f"127.0.0.1:{GCS_PORT} (QGroundControl); G = --gcs-base-port")
    p.add_argument("--gcs-base-port", type=int, default=GCS_BASE_PORT, metavar="G",
                   help=f"local ports of the GCS link (default {GCS_BASE_PORT})")
    p.add_argument("--gcs-port", type=int, default=GCS_PORT, metavar="PORT",
                   help=f"where the GCS link sends (default {GCS_PORT})")
    p.add_argument("--lethal", action="store_true",
                   help="shoot vehicles down with the true P_s of each cell entered")
    p.add_argument("--no-telemetry", action="store_true",
                   help="no telemetry streams (HEARTBEAT and MISSION_CURRENT still go out)")
    p.add_argument("--telemetry-cap", type=float, default=None, metavar="HZ",
                   help="cap every telemetry stream at HZ (simulated time)")
    p.add_argument("--dt", type=float, default=0.02, metavar="S",
                   help="physics step in simulated seconds (default 0.02)")
    p.add_argument("--protocol-clock", choices=("wall", "sim"), default="wall",
                   help="clock of the mission protocol timers (default wall)")
    p.add_argument("--retry", default="adaptive", metavar="adaptive|px4",
                   help="re-request timer of the PX4 vehicles' mission server in an upload: "
                        "adaptive (default: after SRTT + 4 RTTVAR of the measured round "
                        "trip, 20 ms to 250 ms, docs/protocol.md \"Transfer timing\") or px4 "
                        "(PX4's fixed 250 ms); ArduPilot vehicles keep ArduPilot's timer")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S simulated seconds, at the first physics step that "
                        "reaches S; with --lockstep also after S wall-clock seconds, "
                        "whichever comes first (simulated time waits for the agents there, "
                        "and with none connected never advances) (default: run until "
                        "interrupted)")
    p.add_argument("--status-every", type=float, default=5.0, metavar="S",
                   help="seconds between status lines when stdout is not a terminal")
    p.add_argument("--autopilot", default="px4", metavar="LIST",
                   help="autopilot the vehicles behave as: px4 (default) or ardupilot "
                        "(ArduCopter: its HEARTBEAT, modes, mission protocol and storage, "
                        "pre-arm checks; docs/sitl.md); a comma-separated list gives one "
                        "per vehicle, e.g. px4,ardupilot,px4")
    p.add_argument("--ready-after", default="5", metavar="S",
                   help="ArduPilot mode: simulated seconds from boot until GPS / EKF are "
                        "ready to arm and mission storage answers (default 5); 'never' for "
                        "a vehicle that never gets ready; a comma-separated list gives one "
                        "per vehicle")
    p.add_argument("--no-sensor", action="store_true",
                   help="the vehicles send no sensor reports (TUNNEL observations); "
                        "everything else is unchanged")
    p.add_argument("--key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing with the 32-byte secret in FILE (32 raw bytes or "
                        "64 hex characters): every vehicle signs all it sends and rejects "
                        "unsigned, badly signed and replayed packets")
    add_link_arguments(p)


def parse_autopilots(text: str, n: int) -> tuple[str, ...]:
    """--autopilot: one name for all vehicles or one per vehicle (InputError otherwise)."""
    names = tuple(a.strip() for a in text.split(","))
    for a in names:
        if a not in AUTOPILOT_NAMES:
            raise InputError(f"--autopilot {text}: {a!r} is not an autopilot (choose from "
                             f"{', '.join(AUTOPILOT_NAMES)})")
    if len(names) not in (1, n):
        raise InputError(f"--autopilot {text}: {len(names)} entries for {n} vehicles (give "
                         "one for all, or one per vehicle)")
    return names


def parse_ready_after(text: str, n: int) -> tuple[float, ...]:
    """--ready-after: seconds (>= 0) or 'never', one for all or one per vehicle."""
    out: list[float] = []
    for part in (a.strip() for a in text.split(",")):
        try:
            v = math.inf if part == "never" else float(part)
        except ValueError:
            v = math.nan
        if not (v >= 0):
            raise InputError(f"--ready-after {text}: {part!r} is not a number of seconds >= 0 "
                             "or 'never'")
        out.append(v)
    if len(out) not in (1, n):
        raise InputError(f"--ready-after {text}: {len(out)} entries for {n} vehicles (give "
                         "one for all, or one per vehicle)")
    return tuple(out)


def options_from_args(args: argparse.Namespace, n: int = 1) -> FleetOptions:
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise InputError(f"--speedup {args.speedup}: must be > 0")
    if not 0 < args.dt <= 1.0:
        raise InputError(f"--dt {args.dt}: must be in (0, 1] seconds")
    if args.telemetry_cap is not None and args.telemetry_cap <= 0:
        raise InputError(f"--telemetry-cap {args.telemetry_cap}: must be > 0 Hz")
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration {args.duration}: must be > 0 s")
    if not (math.isfinite(args.status_every) and args.status_every > 0):
        raise InputError(f"--status-every {args.status_every}: must be > 0 s")
    if args.retry not in RETRY_TIMERS:
        raise InputError(f"--retry {args.retry}: choose from {', '.join(RETRY_TIMERS)}")
    link = link_config_from_args(args)
    if link.range_m is not None:
        raise InputError("--link-range: a range limit applies between vehicles (the swarm "
                         "link of mavplan replan / mavplan link), not to a vehicle's link "
                         "to its client")
    return FleetOptions(model=args.model, speedup=args.speedup, seed=args.seed,
                        base_port=args.base_port, remote_base_port=args.remote_base_port,
                        lethal=args.lethal, telemetry=not args.no_telemetry,
                        telemetry_cap_hz=args.telemetry_cap, dt=args.dt,
                        protocol_clock=args.protocol_clock, lockstep=args.lockstep,
                        adaptive_retry=RETRY_TIMERS[args.retry],
                        gcs_base_port=args.gcs_base_port if args.gcs_link else None,
                        gcs_remote=(HOST, args.gcs_port),
                        link=None if link.perfect else link,
                        signing_key=None if args.key is None else load_key(args.key),
                        autopilot=parse_autopilots(args.autopilot, n),
                        sensor=not args.no_sensor,
                        ready_after_s=parse_ready_after(args.ready_after, n))


def _check_ports(args: argparse.Namespace, n: int) -> None:
    if args.gcs_link and not (1 <= args.gcs_base_port <= 65535 - n + 1):
        raise InputError(f"--gcs-base-port {args.gcs_base_port}: not a valid UDP port base")
    if not 1 <= args.gcs_port <= 65535:
        raise InputError(f"--gcs-port {args.gcs_port}: not a valid UDP port")
    for flag, base in (("--base-port", args.base_port),
                       ("--remote-base-port", args.remote_base_port
                        if args.remote_base_port is not None
                        else args.base_port + REMOTE_OFFSET)):
        if not (base >= 1 and base + n - 1 <= 65535):
            raise InputError(f"{flag} {base}: ports {base}..{base + n - 1} are not all valid "
                             f"UDP ports for {n} vehicles")


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    opts = options_from_args(args, len(scenario.fleet.uavs))
    _check_ports(args, len(scenario.fleet.uavs))
    try:
        fleet = Fleet(scenario, opts)
    except OSError as exc:
        flags = "--base-port" + (" / --gcs-base-port" if args.gcs_link else "")
        raise InputError(f"{flags} {args.base_port}: cannot bind the vehicles' UDP "
                         f"ports: {exc.strerror or exc}") from None
    def _stop(signum: int, frame: FrameType | None) -> None:
        fleet.request_stop()

    # before anything is printed: whoever reads our ports may signal us at once
    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    out = sys.stdout
    tty = out.isatty()
    try:
        for v, (sysid, port, remote) in zip(fleet.vehicles, fleet.ports(), strict=True):
            gcs = (f", gcs udp {opts.host}:{fleet.gcs_ports[sysid - 1]} -> "
                   f"{opts.gcs_remote[0]}:{opts.gcs_remote[1]}" if fleet.gcs_ports else "")
            print(f"vehicle {sysid} (uav {v.uav.id}, start {list(v.uav.start)}): "
                  f"udp {opts.host}:{port} -> {remote[0]}:{remote[1]} sysid {sysid} compid 1 "
                  f"model {opts.model} autopilot {v.ap.name}{gcs}", file=out)
        pace = "lockstep" if opts.lockstep else f"speedup {opts.speedup:g}"
        signed = ", signed" if opts.signing_key is not None else ""
        print(f"{len(fleet.vehicles)} vehicles, {pace}, seed {opts.seed}{signed}; "
              "Ctrl-C to stop", file=out, flush=True)
        last = [time.perf_counter()]
        every = 0.5 if tty else max(args.status_every, 0.1)

        def _status(f: Fleet) -> bool:
            now = time.perf_counter()
            if now - last[0] >= every:
                last[0] = now
                line = f.status_line()
                if tty:
                    out.write("\r" + line + "\x1b[K")
                    out.flush()
                else:
                    print(line, file=out, flush=True)
            return False

        # lockstep holds simulated time until every agent acknowledges: the wall clock
        # bounds the run too, or it would never end without agents
        fleet.run(until=_status, max_sim_s=args.duration,
                  max_wall_s=args.duration if opts.lockstep else None)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        fleet.close()
    if tty:
        out.write("\n")
    print("stopped: " + fleet.status_line(), file=out, flush=True)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sitl", description=DESCRIPTION)
    add_arguments(p)
    return p


DESCRIPTION = ("Run one simulated vehicle per UAV of SCENARIO in one process, speaking "
               "MAVLink 2 over UDP on PX4 SITL's ports, as PX4 (default) or ArduCopter "
               "(--autopilot).")


def main(argv: list[str] | None = None) -> int:
    import logging

    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        return run(args)
    except InputError as exc:
        print(f"sitl: error: {exc}", file=sys.stderr)
        return 2


def register_into(sub: Any) -> None:
    p = sub.add_parser("sitl", help="run simulated PX4 or ArduCopter vehicles for a scenario",
                       description=DESCRIPTION)
    add_arguments(p)
    p.set_defaults(func=run)
