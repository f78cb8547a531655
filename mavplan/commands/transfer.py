"""`mavplan upload` and `mavplan download`: mission files to and from a vehicle.

The vehicle is found by its HEARTBEAT (we send ours once a second meanwhile, so that a
vehicle behind `udpout:` learns where we are); its autopilot decides whether seq 0 is a
home placeholder (ArduPilot, docs/missions.md#home). Failures are one line and exit 2:
a bad URL or key, no vehicle answering, the vehicle refusing (its MAV_MISSION_RESULT name),
or --verify finding a different plan on the vehicle.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mavlink_bridge  # noqa: F401  (MAVLink 2 first)
from mavlink_bridge.connection import (
    DEFAULT_GCS_COMPONENT,
    DEFAULT_GCS_SYSTEM,
    MavConnection,
    open_connection,
)
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.mission_client import (
    MissionClient,
    MissionError,
    MissionTimeout,
    MissionTransferError,
    compare_plans,
)
from mavlink_bridge.signing import SigningConfig, load_key
from mavplan.commands.missions import file_kind, load_mission_file
from mission_planner.autopilot_storage import autopilot_name
from mission_planner.errors import InputError
from mission_planner.mission_items import (
    GLOBAL_FRAMES,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_NAMES,
    MISSION_TYPE_RALLY,
    MissionItem,
)
from mission_planner.plan_file import PlanData, make_plan, write_plan
from mission_planner.wpl_file import write_wpl

log = logging.getLogger(__name__)

TYPE_LABEL = {v: k for k, v in MISSION_TYPE_NAMES.items()}


class TransferError(InputError):
    """A transfer that failed in a way the user must act on (one line, exit 2)."""


def register(sub: Any) -> None:
    up = sub.add_parser("upload", help="upload a .plan / .waypoints file to a vehicle",
                        description="Upload a mission (and the file's fence and rally points) "
                                    "with the MAVLink mission protocol.")
    up.add_argument("file", metavar="FILE", help=".plan (QGroundControl) or .waypoints file")
    _common(up)
    up.add_argument("--verify", action="store_true",
                    help="download again and compare with what was sent, in the form the "
                         "vehicle's autopilot (from its HEARTBEAT) stores: ArduPilot keeps "
                         "only some parameters of each command, PX4 re-formats some")
    up.set_defaults(func=cmd_upload)

    down = sub.add_parser("download", help="download a vehicle's mission to a file",
                          description="Download the plan held by a vehicle.")
    down.add_argument("-o", "--output", required=True, metavar="FILE",
                      help=".plan or .waypoints file to write")
    _common(down)
    down.set_defaults(func=cmd_download)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", required=True, metavar="URL",
                   help="udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT "
                        "(e.g. udpin:127.0.0.1:14540 for SITL vehicle 0)")
    p.add_argument("--type", choices=sorted(MISSION_TYPE_NAMES), default=None,
                   help="plan type (default: every list in a .plan file, else mission)")
    p.add_argument("--key", metavar="FILE", default=None,
                   help="sign with the 32-byte secret in FILE (raw or 64 hex characters)")
    p.add_argument("--target-system", type=int, default=None, metavar="N",
                   help="vehicle system id (default: the first vehicle heard)")
    p.add_argument("--target-component", type=int, default=1, metavar="N",
                   help="vehicle component id (default 1)")
    p.add_argument("--system-id", type=int, default=DEFAULT_GCS_SYSTEM, metavar="N",
                   help=f"our system id (default {DEFAULT_GCS_SYSTEM})")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S",
                   help="seconds to wait for the vehicle's heartbeat (default 5)")


# ------------------------------------------------------------------------------ plumbing


def _check_common(args: argparse.Namespace) -> None:
    """The numeric flags of _common, before anything is opened."""
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise InputError(f"--timeout {args.timeout:g}: must be > 0 s")
    if args.target_system is not None and not 1 <= args.target_system <= 255:
        raise InputError(f"--target-system {args.target_system}: must be 1..255")
    if not 0 <= args.target_component <= 255:
        raise InputError(f"--target-component {args.target_component}: must be 0..255")
    if not 1 <= args.system_id <= 255:
        raise InputError(f"--system-id {args.system_id}: must be 1..255")


def _connect(args: argparse.Namespace) -> tuple[MavConnection, MissionClient]:
    signing = SigningConfig(load_key(args.key)) if args.key else None
    conn = open_connection(args.connect, args.system_id, DEFAULT_GCS_COMPONENT, signing)
    try:
        sysid, autopilot = _find_vehicle(conn, args.connect, args.target_system, args.timeout)
    except BaseException:
        conn.close()
        raise
    client = MissionClient(conn, sysid, args.target_component)
    client.autopilot = autopilot
    return conn, client


def _find_vehicle(conn: MavConnection, url: str, sysid: int | None,
                  timeout: float) -> tuple[int, int]:
    """(system id, MAV_AUTOPILOT) of the first vehicle heartbeat, sending ours meanwhile."""
    deadline = conn.now() + timeout
    next_beat = conn.now()
    while conn.now() < deadline:
        if conn.now() >= next_beat:
            conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                    mavlink.MAV_STATE_ACTIVE)
            next_beat = conn.now() + 1.0
        msg = conn.recv(min(0.2, max(0.0, deadline - conn.now())))
        if (msg is not None and msg.get_type() == "HEARTBEAT"
                and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
                and (sysid is None or msg.get_srcSystem() == sysid)):
            return int(msg.get_srcSystem()), int(msg.autopilot)
    who = f"no heartbeat from system {sysid}" if sysid is not None else "no vehicle heard"
    extra = ""
    if conn.stats.rejected_signing:
        extra = f" ({conn.stats.rejected_signing} packets failed the signature check)"
    raise TransferError(f"--connect {url}: {who} within {timeout:g} s{extra}")


class ProgressBar:
    """`label [#####.....] 12/50` on stderr, redrawn in place."""

    def __init__(self, label: str, stream: Any = None, width: int = 30) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self._last: tuple[int, int] | None = None

    def __call__(self, done: int, total: int) -> None:
        if (done, total) == self._last:
            return
        self._last = (done, total)
        filled = self.width if total == 0 else self.width * done // max(total, 1)
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {done}/{total}")
        self.stream.flush()

    def close(self) -> None:
        if self._last is not None:
            self.stream.write("\n")
            self.stream.flush()


def _run(client: MissionClient, what: str, label: str, fn: Callable[..., Any],
         *args: Any) -> Any:
    """fn(*args, progress=<bar>) with mission errors turned into one-line TransferErrors."""
    bar = ProgressBar(label)
    try:
        return fn(*args, progress=bar)
    except MissionTransferError as exc:
        raise TransferError(f"vehicle refused the {what}: {exc.result_name}") from None
    except MissionTimeout as exc:
        hint = ""
        if client.conn.signing is None and client.conn.stats.signed_unchecked:
            hint = " (the vehicle signs its messages: give its key with --key)"
        raise TransferError(f"{what} failed: {exc}{hint}") from None
    except MissionError as exc:
        raise TransferError(f"{what} failed: {exc}") from None
    finally:
        bar.close()


def _lists(data: PlanData) -> dict[int, list[MissionItem]]:
    return {MISSION_TYPE_MISSION: data.mission, MISSION_TYPE_FENCE: data.fence,
            MISSION_TYPE_RALLY: data.rally}


# ------------------------------------------------------------------------------ commands


def cmd_upload(args: argparse.Namespace) -> int:
    path = Path(args.file)
    file_kind(path, "FILE")
    _check_common(args)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    conn, client = _connect(args)
    with conn:
        autopilot = "ardupilot" if client.is_ardupilot else "px4"
        lists = _lists(load_mission_file(path, autopilot))
        if args.type is not None:
            types = [MISSION_TYPE_NAMES[args.type]]
        else:
            types = [t for t, items in lists.items() if items] or [MISSION_TYPE_MISSION]
        for mtype in types:
            items = lists[mtype]
            label = f"upload {TYPE_LABEL[mtype]}"
            result = _run(client, f"{TYPE_LABEL[mtype]} upload", label, client.upload, items,
                          mtype)
            note = " (final ACK lost; confirmed by download)" if result.recovered else ""
            print(f"uploaded {len(items)} {TYPE_LABEL[mtype]} item(s) to system "
                  f"{client.target_system}{note}")
            if args.verify:
                got = _run(client, f"{TYPE_LABEL[mtype]} download",
                           f"verify {TYPE_LABEL[mtype]}", client.download, mtype)
                # in the stored form of the vehicle's autopilot (its HEARTBEAT): ArduCopter
                # keeps only some params of each command, PX4 re-formats frames and yaw
                diffs = compare_plans(items, got, skip_home=client.is_ardupilot
                                      and mtype == MISSION_TYPE_MISSION,
                                      autopilot=autopilot_name(client.autopilot))
                if diffs:
                    raise TransferError(f"--verify: {TYPE_LABEL[mtype]} on system "
                                        f"{client.target_system} differs: {diffs[0]}"
                                        + (f" (+{len(diffs) - 1} more)" if len(diffs) > 1
                                           else ""))
                print(f"verified {len(got)} {TYPE_LABEL[mtype]} item(s)")
    return 0


def cmd_download(args: argparse.Namespace) -> int:
    out = Path(args.output)
    kind = file_kind(out, "-o")
    _check_common(args)
    conn, client = _connect(args)
    with conn:
        autopilot = "ardupilot" if client.is_ardupilot else "px4"
        if args.type is not None:
            types = [MISSION_TYPE_NAMES[args.type]]
        else:
            types = [MISSION_TYPE_MISSION] + ([MISSION_TYPE_FENCE, MISSION_TYPE_RALLY]
                                              if kind == "plan" else [])
        lists: dict[int, list[MissionItem]] = {MISSION_TYPE_MISSION: [],
                                               MISSION_TYPE_FENCE: [], MISSION_TYPE_RALLY: []}
        for mtype in types:
            lists[mtype] = _run(client, f"{TYPE_LABEL[mtype]} download",
                                f"download {TYPE_LABEL[mtype]}", client.download, mtype)
        home = _home(client, lists[MISSION_TYPE_MISSION])
    if kind == "plan":
        write_plan(out, make_plan(lists[MISSION_TYPE_MISSION], home, autopilot,
                                  lists[MISSION_TYPE_FENCE], lists[MISSION_TYPE_RALLY]))
    else:
        mtype = types[0]
        write_wpl(out, lists[mtype], home, autopilot)
    counts = ", ".join(f"{len(lists[t])} {TYPE_LABEL[t]}" for t in types)
    print(f"downloaded {counts} item(s) from system {client.target_system} to {out}")
    return 0


def _home(client: MissionClient, mission: list[MissionItem]) -> tuple[float, float, float]:
    """Home for the file: ArduPilot's seq 0, else HOME_POSITION, else the first position."""
    if client.is_ardupilot and mission:
        h = mission[0]
        return h.x / 1e7, h.y / 1e7, h.z
    conn = client.conn
    conn.mav.command_long_send(client.target_system, client.target_component,
                               mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                               mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
    msg = conn.recv_match(lambda m: m.get_type() == "HOME_POSITION"
                          and m.get_srcSystem() == client.target_system, 1.0)
    if msg is not None:
        return msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0
    for it in mission:
        if it.frame in GLOBAL_FRAMES and (it.x or it.y):
            return it.x / 1e7, it.y / 1e7, 0.0
    return 0.0, 0.0, 0.0
