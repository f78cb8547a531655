"""`mavplan replan` (the daemon) and `mavplan demo` (SITL + daemon on loopback)."""

from __future__ import annotations

import argparse
import faulthandler
import ipaddress
import math
import signal
import socket
import sys
import threading
from pathlib import Path
from typing import Any

from mavlink_bridge.connection import parse_url
from mavlink_bridge.link import add_link_arguments, link_config_from_args
from mavplan.commands.planning import _config, _planner_flags, check_flags
from mavplan.daemon.autopilots import AUTOPILOT_CHOICES
from mavplan.daemon.sensors import SENSOR_CHOICES
from mission_planner.errors import InputError
from mission_planner.scenario import load_scenario


def register(sub: Any) -> None:
    p = sub.add_parser(
        "replan", help="the mission-loop daemon: one planning agent per UAV",
        description="Run one planning agent per UAV of SCENARIO (or only those of --uav). "
                    "Agent i connects to its vehicle (--vehicle, by default "
                    "udpin:127.0.0.1:(connect-base + i), PX4's API port), waits until it is "
                    "ready to arm, uploads the first mission, arms and starts it the way its "
                    "autopilot (PX4 or ArduPilot) expects, shares every observation with the "
                    "other agents over MAVLink (swarm ports swarm-port + i, or --swarm-bind "
                    "and --peer) and replans and re-uploads while the vehicle flies. Stops on "
                    "Ctrl-C / SIGTERM, or with --exit-when-done once every vehicle arrived, "
                    "was lost or failed to start. Exit code 1 if a vehicle failed to start.")
    p.add_argument("scenario", metavar="SCENARIO", help="bundled name or path to a .toml file")
    p.add_argument("--connect-base", type=int, default=14540, metavar="PORT",
                   help="agent i listens on 127.0.0.1:PORT+i for vehicle i (default 14540)")
    p.add_argument("--swarm-port", type=int, default=15540, metavar="P",
                   help="agent i binds 127.0.0.1:P+i for the swarm link (default 15540)")
    p.add_argument("--vehicle", action="append", default=[], metavar="ID=URL",
                   help="UAV ID's vehicle is at URL, any pymavlink connection string "
                        "(udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyACM0,57600);"
                        " repeatable; default udpin:127.0.0.1:(connect-base + i)")
    p.add_argument("--uav", action="append", type=str, default=[], metavar="ID",
                   help="run only the agent of UAV ID (repeatable): one process per "
                        "companion computer; the others run elsewhere")
    p.add_argument("--swarm-bind", metavar="HOST:PORT",
                   help="bind the (first) local agent's swarm socket here (default "
                        "127.0.0.1:(swarm-port + i)); an address off loopback needs --key")
    p.add_argument("--peer", action="append", default=[], metavar="ID=HOST:PORT",
                   help="the agent of UAV ID listens at HOST:PORT (repeatable); with any "
                        "--peer the swarm is this process's agents plus exactly these")
    p.add_argument("--autopilot", choices=AUTOPILOT_CHOICES, default="auto",
                   help="how to drive the vehicles: px4, ardupilot, or auto (default: per "
                        "vehicle, from its HEARTBEAT)")
    p.add_argument("--sensor", choices=SENSOR_CHOICES, default="auto",
                   help="where observations come from: the vehicle's own reports, emulated "
                        "from its positions and the scenario's ground truth, or auto "
                        "(default: emulated if the vehicle sends no reports after arming)")
    p.add_argument("--ready-timeout", type=float, default=60.0, metavar="S",
                   help="give up on a vehicle not ready to arm (or silent) after S seconds "
                        "(default 60); the others fly on")
    p.add_argument("--key", type=Path, metavar="FILE",
                   help="sign every link with the 32-byte secret in FILE (MAVLink 2 signing)")
    p.add_argument("--gcs", action="append", default=[], metavar="URL",
                   help="ground link (repeatable): udpout:HOST:PORT to a ground station "
                        "listening there (QGroundControl, MAVProxy: 14550) or one "
                        "udpin:HOST:PORT; every agent is component 191 of its vehicle's "
                        "system with the MP_* planner parameters (docs/parameters.md)")
    p.add_argument("--state", type=Path, metavar="DIR",
                   help="durable observation log per agent (fsync'd); restart resumes from it")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--w", type=float, help="fixed weight in [0, 1]")
    mode.add_argument("--bound", type=float, help="time bound B >= 1 (see --search)")
    _planner_flags(p)
    p.add_argument("--lockstep", action="store_true",
                   help="acknowledge every SITL lockstep step (run the SITL with --lockstep)")
    p.add_argument("--exit-when-done", action="store_true",
                   help="exit once every vehicle arrived or was lost")
    p.add_argument("--report", type=Path, metavar="FILE",
                   help="write a JSON report (flights, replans, message counts) at exit")
    p.add_argument("--missions-dir", type=Path, metavar="DIR",
                   help="save every uploaded mission as a .plan file")
    p.add_argument("--tlog-dir", type=Path, metavar="DIR",
                   help="write a MAVLink telemetry log (.tlog) per vehicle")
    p.add_argument("--status-every", type=float, default=2.0, metavar="S",
                   help="seconds between status lines (default 2)")
    add_link_arguments(p)
    p.set_defaults(func=cmd_replan, needs_kernels=True)

    p = sub.add_parser(
        "demo", help="fly the whole loop on loopback and print the paper's Table 2",
        description="Start the SITL and the replan daemon as separate processes on loopback, "
                    "fly the fleet of SCENARIO (default paper) over real UDP MAVLink once per "
                    "configuration (w = 1, 0.5, 0 and bound 1.2 by default), then "
                    "print Table 2 and write figures, every uploaded mission (.plan), a "
                    ".tlog per vehicle and report.json into --out.")
    p.add_argument("scenario", metavar="SCENARIO", nargs="?", default="paper",
                   help="bundled name or path to a .toml file (default paper)")
    p.add_argument("--w", type=float, action="append", default=[],
                   help="fixed weight; repeatable (default: 1, 0.5, 0 and --bound 1.2)")
    p.add_argument("--bound", type=float, action="append", default=[], help="repeatable")
    _planner_flags(p)
    p.add_argument("--out", type=Path, default=Path("mavplan-demo"), metavar="DIR",
                   help="output folder (default ./mavplan-demo/)")
    p.add_argument("--no-lockstep", dest="lockstep", action="store_false",
                   help="run in real time at --speedup instead of lockstep")
    p.add_argument("--speedup", type=float, default=20.0,
                   help="SITL speed-up without lockstep (default 20)")
    p.add_argument("--model", choices=("ideal", "quad", "plane"), default="ideal")
    p.add_argument("--base-port", type=int, default=14580,
                   help="SITL vehicle i binds P+i and sends to P-40+i (default 14580)")
    p.add_argument("--swarm-port", type=int, default=15540)
    p.add_argument("--lethal", action="store_true")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timeout", type=float, default=300.0,
                   help="wall seconds allowed per configuration (default 300)")
    p.add_argument("--autopilot", default="px4", metavar="LIST",
                   help="the simulated vehicles behave as px4 (default) or ardupilot "
                        "(ArduCopter), or a comma-separated list, one per vehicle; the daemon "
                        "drives each with the matching adapter")
    p.add_argument("--sensor", choices=("vehicle", "emulated"), default="vehicle",
                   help="vehicle (default): the SITL reports what it senses; emulated: it "
                        "reports nothing and the daemon emulates the sensor from positions")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="configurations flown at once (default: all of them in lockstep, "
                        "where a flight does not depend on timing; 1 with --no-lockstep). "
                        "With more than one, the first uses --base-port and --swarm-port, "
                        "the others free port blocks on 127.0.0.1")
    p.add_argument("--json", action="store_true", help="print report.json instead of the table")
    p.set_defaults(func=cmd_demo, needs_kernels=True)


def cmd_replan(args: argparse.Namespace) -> int:
    from mavlink_bridge.signing import SigningConfig, load_key
    from mavplan.daemon.ground import parse_gcs_urls
    from mavplan.daemon.runner import DaemonOptions, FleetDaemon, write_json_atomic

    check_flags(args)
    _positive(args.status_every, "--status-every")
    for flag, folder in (("--state", args.state), ("--missions-dir", args.missions_dir),
                         ("--tlog-dir", args.tlog_dir)):
        _folder(folder, flag)
    scenario = load_scenario(args.scenario)
    config = _config(scenario, args, args.w, args.bound)
    link = link_config_from_args(args)
    signing = SigningConfig(load_key(args.key)) if args.key else None
    parse_gcs_urls(args.gcs)
    for flag, port in (("--connect-base", args.connect_base), ("--swarm-port", args.swarm_port)):
        if not 1024 <= port <= 65535 - len(scenario.fleet.uavs):
            raise InputError(f"{flag} {port}: must leave room for {len(scenario.fleet.uavs)} "
                             "ports within 1024..65535")
    vehicles = {uid: url for uid, url in (_vehicle_spec(v) for v in args.vehicle)}
    uavs = [_uav_id("--uav", u) for u in args.uav]
    peers = dict(_peer_spec(p) for p in args.peer)
    bind = None if args.swarm_bind is None else _host_port("--swarm-bind", args.swarm_bind)
    if bind is not None and not _loopback(bind[0]) and signing is None:
        raise InputError(f"--swarm-bind {args.swarm_bind}: a swarm address off loopback "
                         "needs --key (observations that steer the fleet are signed)")
    if not args.ready_timeout > 0:
        raise InputError(f"--ready-timeout {args.ready_timeout}: must be > 0 seconds")
    daemon = FleetDaemon(DaemonOptions(
        scenario=scenario, run=config, connect_base=args.connect_base,
        swarm_port=args.swarm_port, lockstep=args.lockstep, signing=signing,
        swarm_link=None if link.perfect else link, state_dir=args.state,
        missions_dir=args.missions_dir, tlog_dir=args.tlog_dir, autopilot=args.autopilot,
        sensor=args.sensor, seed=args.seed, ready_timeout=args.ready_timeout,
        vehicles=vehicles, uavs=uavs, swarm_bind=bind, peers=peers, gcs=list(args.gcs)))
    for a in daemon.agents:
        print(f"uav {a.uav_id}: vehicle {a.opts.vehicle_url}, swarm "
              f"{a.opts.swarm_bind[0]}:{a.opts.swarm_bind[1]}", flush=True)
    stop = threading.Event()
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # `kill -USR1 PID`: thread dump

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        daemon.start()
        while not stop.is_set():
            if daemon.wait(status=lambda s: print(s, flush=True), period=args.status_every,
                           timeout=0.5):
                if args.exit_when_done:
                    break
                # all agents finished: stay up until stopped (a daemon), nothing to do
                stop.wait(0.5)
    finally:
        daemon.stop()
        for s, h in old.items():
            signal.signal(s, h)
        print(daemon.status_line(), flush=True)
        if args.report is not None:
            write_json_atomic(args.report, daemon.report())
    failed = [a.report.error for a in daemon.agents if a.report.error]
    for err in failed:
        print(f"error: {err}", file=sys.stderr, flush=True)
    return 1 if failed else 0


def _uav_id(flag: str, text: str) -> int:
    try:
        uid = int(text)
    except ValueError:
        raise InputError(f"{flag} {text!r}: a UAV id is an integer") from None
    if uid < 0:
        raise InputError(f"{flag} {text!r}: a UAV id is >= 0")
    return uid


def _split_id(flag: str, spec: str, what: str) -> tuple[int, str]:
    uid, sep, rest = spec.partition("=")
    if not sep or not rest:
        raise InputError(f"{flag} {spec!r}: expected ID={what}")
    return _uav_id(flag, uid.strip()), rest.strip()


def _vehicle_spec(spec: str) -> tuple[int, str]:
    uid, url = _split_id("--vehicle", spec, "URL")
    try:
        parse_url(url)
    except InputError:
        raise InputError(f"--vehicle {spec!r}: expected ID=URL with URL udpin:HOST:PORT, "
                         "udpout:HOST:PORT, tcp:HOST:PORT or a serial device such as "
                         "/dev/ttyACM0,57600") from None
    return uid, url


def _host_port(flag: str, text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise InputError(f"{flag} {text!r}: expected HOST:PORT with a port in 1..65535")
    try:
        socket.getaddrinfo(host, None, socket.AF_INET)
    except OSError:
        raise InputError(f"{flag} {text!r}: unknown host {host!r}") from None
    return host, int(port)


def _peer_spec(spec: str) -> tuple[int, tuple[str, int]]:
    uid, addr = _split_id("--peer", spec, "HOST:PORT")
    return uid, _host_port("--peer", addr)


def _loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except (OSError, ValueError):
        return False


def cmd_demo(args: argparse.Namespace) -> int:
    from mavplan.demo import DemoOptions, run_demo

    check_flags(args)
    _positive(args.speedup, "--speedup")
    _positive(args.timeout, "--timeout")
    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs {args.jobs}: must be at least 1")
    _folder(args.out, "--out")
    scenario = load_scenario(args.scenario)
    kinds = [k.strip() for k in args.autopilot.split(",")]
    if not all(k in ("px4", "ardupilot") for k in kinds) or len(kinds) not in (
            1, len(scenario.fleet.uavs)):
        raise InputError(f"--autopilot {args.autopilot!r}: expected px4, ardupilot, or one of "
                         f"them per vehicle ({len(scenario.fleet.uavs)}), comma-separated")
    ws = args.w
    bounds = args.bound
    if not ws and not bounds:
        ws, bounds = [1.0, 0.5, 0.0], [1.2]
    configs = [_config(scenario, args, w, None) for w in ws]
    configs += [_config(scenario, args, None, b) for b in bounds]
    opts = DemoOptions(scenario_ref=args.scenario, scenario=scenario, configs=configs,
                       out=args.out, lockstep=args.lockstep, speedup=args.speedup,
                       model=args.model, base_port=args.base_port,
                       swarm_port=args.swarm_port, lethal=args.lethal, seed=args.seed,
                       timeout=args.timeout, planner_flags=_flags_of(args),
                       autopilot=",".join(kinds), sensor=args.sensor, jobs=args.jobs)
    return run_demo(opts, json_out=args.json, stream=sys.stdout)


def _positive(value: float, flag: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{flag} {value:g}: must be > 0")


def _folder(path: Path | None, flag: str) -> None:
    if path is not None and path.exists() and not path.is_dir():
        raise InputError(f"{flag}: {path} exists and is not a folder")


def _flags_of(args: argparse.Namespace) -> list[str]:
    out: list[str] = []
    for flag, attr in (("--criterion", "criterion"), ("--psi", "psi"), ("--cost", "cost"),
                       ("--w-step", "w_step")):
        v = getattr(args, attr)
        if v is not None:
            out += [flag, str(v)]
    return out
