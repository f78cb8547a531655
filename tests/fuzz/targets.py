"""Fuzz targets: every parser and every network input of mavplan (docs/testing.md, Fuzzing).

Each target takes one fuzzer input (bytes) and feeds it to one entry point. The
properties are checked here: a file parser may only raise its InputError (the CLI turns
that into one line and exit code 2), `mavplan check` may only list defects, a network
receiver must count and drop what it cannot use and never raise, and the mission client
must end with a result or a MissionError. Anything else escapes and is a finding.
Hangs and memory growth are caught by the runner (libFuzzer -timeout / -rss_limit_mb).

MAVLink inputs are built structure-aware: the input picks a message type and its field
values, and the frame is encoded with a valid CRC, so the fuzzer reaches the handlers
instead of stopping at the checksum; a share of raw bytes is mixed in.
"""

from __future__ import annotations

import contextlib
import math
import struct
import tomllib
from collections.abc import Callable
from typing import Any

from mavlink_bridge.dialect import mavlink

__all__ = ["TARGETS", "SEEDS", "Input"]


class Input:
    """A small FuzzedDataProvider (atheris' own is used when it runs; this one lets the
    regression tests replay inputs without atheris)."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    def remaining(self) -> int:
        return len(self.data) - self.pos

    def take(self, n: int) -> bytes:
        out = self.data[self.pos:self.pos + n]
        self.pos += len(out)
        return out

    def int_in(self, lo: int, hi: int) -> int:
        span = hi - lo + 1
        width = max(1, (span.bit_length() + 7) // 8)
        raw = self.take(width)
        return lo + int.from_bytes(raw.ljust(width, b"\0"), "little") % span

    def float_(self) -> float:
        raw = self.take(4).ljust(4, b"\0")
        return float(struct.unpack("<f", raw)[0])

    def rest(self) -> bytes:
        return self.take(self.remaining())


# --------------------------------------------------------------------------- files


def _text(data: bytes) -> str:
    return data.decode("utf-8", errors="replace")


def fuzz_scenario_toml(data: bytes) -> None:
    from mission_planner.errors import ScenarioError
    from mission_planner.scenario import parse_scenario

    try:
        doc = tomllib.loads(_text(data))
    except tomllib.TOMLDecodeError:
        return  # load_scenario turns this into ScenarioError ("malformed TOML")
    with contextlib.suppress(ScenarioError):
        parse_scenario(doc, "fuzz.toml")


def fuzz_plan_file(data: bytes) -> None:
    from mission_planner.errors import MissionFileError
    from mission_planner.mission_check import check
    from mission_planner.plan_file import parse_plan, plan_to_json, scan_plan

    text = _text(data)
    try:
        scan = scan_plan(text, "fuzz.plan")
    except MissionFileError:
        return
    for ap in ("px4", "ardupilot"):
        for items, mtype in ((scan.data.mission, 0), (scan.data.fence, 1),
                             (scan.data.rally, 2)):
            for p in check(items, ap, mission_type=mtype):
                assert isinstance(p.message, str) and "\n" not in p.message
    try:
        data_ = parse_plan(text, "fuzz.plan")
        plan_to_json(data_)
    except MissionFileError:
        pass


def fuzz_wpl_file(data: bytes) -> None:
    from dataclasses import replace

    from mission_planner.errors import MissionFileError
    from mission_planner.mission_check import check
    from mission_planner.wpl_file import format_wpl, parse_wpl, scan_wpl

    text = _text(data)
    try:
        scan = scan_wpl(text, "fuzz.waypoints")
    except MissionFileError:
        return
    if scan.rows:
        mtype = scan.mission_type
        items = [r.item if i == 0 else replace(r.item, mission_type=mtype)
                 for i, r in enumerate(scan.rows)]
        for ap in ("px4", "ardupilot"):
            check(items, ap, mission_type=mtype, home_row=True)
    try:
        wpl = parse_wpl(text, "fuzz.waypoints")
        format_wpl(wpl.items, wpl.home)
    except MissionFileError:
        pass


# --------------------------------------------------------------------------- payloads


def fuzz_observation_payload(data: bytes) -> None:
    from mavlink_bridge.observations import (
        ObservationDecodeError,
        ObservationReceiver,
        decode_observation,
    )

    with contextlib.suppress(ObservationDecodeError):
        decode_observation(data)
    rx = ObservationReceiver(grid_size=(64, 64))
    rx.handle_payload(data)
    s = rx.stats
    assert s.accepted + s.malformed + s.duplicates + (1 if s.out_of_grid_cells else 0) >= 1


def fuzz_lockstep_payload(data: bytes) -> None:
    from mavlink_bridge import lockstep

    with contextlib.suppress(lockstep.LockstepDecodeError):
        lockstep.decode(data)


# --------------------------------------------------------------------------- MAVLink

# messages a vehicle port or an agent link acts on, plus a few it must ignore
_MESSAGES = [mavlink.mavlink_map[mid] for mid in sorted({
    mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_MISSION_COUNT,
    mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT, mavlink.MAVLINK_MSG_ID_MISSION_REQUEST,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, mavlink.MAVLINK_MSG_ID_MISSION_ACK,
    mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL, mavlink.MAVLINK_MSG_ID_MISSION_SET_CURRENT,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, mavlink.MAVLINK_MSG_ID_COMMAND_LONG,
    mavlink.MAVLINK_MSG_ID_COMMAND_INT, mavlink.MAVLINK_MSG_ID_COMMAND_ACK,
    mavlink.MAVLINK_MSG_ID_TUNNEL, mavlink.MAVLINK_MSG_ID_SET_MODE,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
    mavlink.MAVLINK_MSG_ID_PARAM_SET, mavlink.MAVLINK_MSG_ID_STATUSTEXT,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM_REACHED,
})]

_INT_RANGES = {"uint8_t": (0, 2**8 - 1), "int8_t": (-2**7, 2**7 - 1),
               "uint16_t": (0, 2**16 - 1), "int16_t": (-2**15, 2**15 - 1),
               "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1),
               "uint64_t": (0, 2**64 - 1), "int64_t": (-2**63, 2**63 - 1)}
_SMALL = (0, 1, 2, 3, 190, 245, 255)  # ids and enum values the handlers look at


def _value(inp: Input, ftype: str, length: int) -> Any:
    if ftype == "char":
        return inp.take(max(1, length))
    if length:
        return [_value(inp, ftype, 0) for _ in range(length)]
    if ftype in ("float", "double"):
        return inp.float_()
    lo, hi = _INT_RANGES[ftype]
    if inp.int_in(0, 3) == 0:  # bias towards the values handlers compare against
        v = _SMALL[inp.int_in(0, len(_SMALL) - 1)]
        return min(max(v, lo), hi)
    return inp.int_in(lo, hi)


def frames(data: bytes, sysid: int = 245, compid: int = 190, limit: int = 24) -> list[bytes]:
    """Datagrams built from the input: valid MAVLink 2 frames of chosen messages, or raw
    bytes (one in eight)."""
    inp = Input(data)
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    out: list[bytes] = []
    while inp.remaining() and len(out) < limit:
        choice = inp.int_in(0, 255)
        if choice < 32:
            out.append(inp.take(inp.int_in(0, 280)))
            continue
        cls = _MESSAGES[choice % len(_MESSAGES)]
        lengths = getattr(cls, "array_lengths", [0] * len(cls.fieldnames))
        by_name = dict(zip(cls.fieldnames, cls.fieldtypes, strict=False))
        len_by_name = dict(zip(cls.ordered_fieldnames, lengths, strict=False))
        args = [_value(inp, by_name[f], len_by_name[f]) for f in cls.fieldnames]
        try:
            msg = cls(*args)
            out.append(bytes(msg.pack(enc)))
        except (struct.error, ValueError, TypeError, OverflowError, AttributeError):
            continue  # a value pymavlink itself cannot encode: not a wire input
    return out


_VEHICLE: list[Any] = []


def _sitl_vehicle() -> Any:
    if not _VEHICLE:
        from mission_planner.scenario import load_scenario
        from sitl.vehicle import Vehicle

        s = load_scenario("small")
        _VEHICLE.append(Vehicle(s, s.fleet.uavs[0], 1))
    return _VEHICLE[0]


def fuzz_sitl_vehicle_port(data: bytes) -> None:
    """Datagrams into a SITL vehicle's port: dropped and counted, never a handler error."""
    v = _sitl_vehicle()
    before = v.stats.handler_errors
    for i, d in enumerate(frames(data)):
        v.receive(d, 1.0 + 0.01 * i)
        v.server.tick(1.0 + 0.01 * i)
    assert v.stats.handler_errors == before, "a vehicle message handler raised"


class _Transport:
    datagram = True

    def __init__(self) -> None:
        self.t = 0.0
        self.inbox: list[bytes] = []
        self.sent = 0

    def write(self, data: bytes) -> None:
        self.sent += 1

    def read(self, timeout: float) -> bytes | None:
        if self.inbox:
            return self.inbox.pop(0)
        self.t += max(timeout, 0.0)
        return None

    def now(self) -> float:
        return self.t

    def close(self) -> None:
        pass


def fuzz_swarm_port(data: bytes) -> None:
    """What an agent's swarm socket does with a datagram: parse, then decode TUNNELs as
    observations or lockstep/digest payloads. Never raises; bad input is counted."""
    from mavlink_bridge import lockstep, planner_share
    from mavlink_bridge.connection import MavConnection
    from mavlink_bridge.observations import ObservationReceiver
    from mission_planner.scenario import PlannerConfig

    base = PlannerConfig()
    conn = MavConnection(_Transport(), 2, 1)
    rx = ObservationReceiver(grid_size=(64, 64))
    for d in frames(data, sysid=3, compid=1):
        for msg in conn.feed(d):
            rx.handle_message(msg)
            if msg.get_type() == "TUNNEL" and msg.payload_type == lockstep.PAYLOAD_TYPE_LOCKSTEP:
                with contextlib.suppress(lockstep.LockstepDecodeError):
                    lockstep.decode(bytes(msg.payload)[:msg.payload_length])
            if (msg.get_type() == "TUNNEL"
                    and msg.payload_type == planner_share.PAYLOAD_TYPE_PLANNER):
                with contextlib.suppress(planner_share.PlannerShareDecodeError):
                    planner_share.decode(bytes(msg.payload)[:msg.payload_length], base)


def fuzz_planner_share_payload(data: bytes) -> None:
    from mavlink_bridge import planner_share
    from mission_planner.scenario import PlannerConfig

    with contextlib.suppress(planner_share.PlannerShareDecodeError):
        s = planner_share.decode(data, PlannerConfig())
        assert planner_share.decode(planner_share.encode(s), PlannerConfig()) == s


def fuzz_ground_port(data: bytes) -> None:
    """What an agent does with a ground station's datagram: parse, then answer the
    parameter protocol. Never raises; a rejected write changes no setting."""
    from mavlink_bridge.connection import MavConnection
    from mavplan.daemon.planner_params import PlannerParams
    from mission_planner.scenario import PlannerConfig

    conn = MavConnection(_Transport(), 1, 191)
    params = PlannerParams(PlannerConfig(w=0.5))
    for d in frames(data):
        for msg in conn.feed(d):
            before = params.config
            out = params.handle(msg)
            if out.rejected:
                assert params.config == before, out.rejected


def fuzz_agent_vehicle_link(data: bytes) -> None:
    """Whatever a 'vehicle' answers, an upload and a download end with a result or a
    MissionError, in bounded (virtual) time."""
    from mavlink_bridge.connection import MavConnection
    from mavlink_bridge.mission_client import MissionClient, MissionError, MissionTiming
    from mission_planner.mission_items import MissionItem, renumber

    t = _Transport()
    t.inbox = frames(data, sysid=1, compid=1, limit=64)
    client = MissionClient(MavConnection(t, 245, 190), 1, 1,
                           MissionTiming(max_retries=1, max_restarts=1))
    plan = renumber([MissionItem(i, 6, 16, 0, 1, 0.0, 2.0, 0.0, math.nan, 473977420 + i,
                                 85455940, 20.0) for i in range(3)])
    for op in (lambda: client.upload(plan), lambda: client.download(0),
               lambda: client.set_current(1), lambda: client.clear(0)):
        with contextlib.suppress(MissionError):
            op()
    assert t.t < 600, "the client waited far beyond its silence budget"


TARGETS: dict[str, Callable[[bytes], None]] = {
    "scenario_toml": fuzz_scenario_toml,
    "plan_file": fuzz_plan_file,
    "wpl_file": fuzz_wpl_file,
    "observation_payload": fuzz_observation_payload,
    "lockstep_payload": fuzz_lockstep_payload,
    "sitl_vehicle_port": fuzz_sitl_vehicle_port,
    "agent_vehicle_link": fuzz_agent_vehicle_link,
    "swarm_port": fuzz_swarm_port,
    "planner_share_payload": fuzz_planner_share_payload,
    "ground_port": fuzz_ground_port,
}


# --------------------------------------------------------------------------- seeds


def _seed_files() -> dict[str, list[bytes]]:
    from importlib import resources

    from mavlink_bridge import lockstep, planner_share
    from mavlink_bridge.observations import Observation, encode_observation
    from mission_planner.mission_builder import build_mission
    from mission_planner.plan_file import make_plan, plan_to_json
    from mission_planner.scenario import (
        BUNDLED_PACKAGE,
        PlannerConfig,
        bundled_names,
        load_scenario,
    )
    from mission_planner.wpl_file import format_wpl

    s = load_scenario("small")
    u = s.fleet.uavs[0]
    path = [(x, u.start[1]) for x in range(u.start[0], u.goal[0] + 1)]
    seeds: dict[str, list[bytes]] = {name: [] for name in TARGETS}
    for name in bundled_names():
        text = resources.files(BUNDLED_PACKAGE).joinpath(name + ".toml").read_text("utf-8")
        seeds["scenario_toml"].append(text.encode())
    for ap in ("px4", "ardupilot"):
        b = build_mission(s, u.id, path, ap)
        seeds["plan_file"].append(plan_to_json(make_plan(b.items, b.home, ap)).encode())
        seeds["wpl_file"].append(format_wpl(b.items, b.home, ap).encode())
    seeds["observation_payload"].append(encode_observation(
        Observation(1, 0, 1000, (((3, 4), True), ((5, 6), False)))))
    seeds["lockstep_payload"] += [lockstep.encode_ack(lockstep.Ack(7))]
    seeds["sitl_vehicle_port"] += [bytes(range(64)), bytes(200)]
    seeds["agent_vehicle_link"] += [bytes(range(200)), bytes(64)]
    seeds["swarm_port"] += [bytes(range(128))]
    seeds["planner_share_payload"] += [planner_share.encode(planner_share.SharedSettings(
        3, 2, PlannerConfig(bound=1.3, criterion="distance")))]
    seeds["ground_port"] += [bytes(range(200)), bytes(range(255, 0, -1))]
    return seeds


def SEEDS() -> dict[str, list[bytes]]:  # noqa: N802  (a table, built lazily)
    return _seed_files()
