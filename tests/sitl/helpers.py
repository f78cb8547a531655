"""Shared helpers for the SITL tests: a tiny pymavlink GCS over a raw UDP socket."""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Callable, Iterable
from typing import Any

from mavlink_bridge.dialect import mavlink as M
from mission_planner.mission_items import MissionItem


def parse(data: bytes) -> list[Any]:
    p = M.MAVLink(None, 0, 0)
    p.robust_parsing = True
    return p.parse_buffer(data) or []


def from_gcs(msg: Any, src: tuple[int, int] = (245, 190)) -> Any:
    """`msg` as the vehicle would receive it from system src (header filled in)."""
    mav = M.MAVLink(None, src[0], src[1])
    out = parse(msg.pack(mav))
    assert len(out) == 1
    return out[0]


def item_msg(it: MissionItem, target: tuple[int, int] = (1, 1)) -> Any:
    return M.MAVLink_mission_item_int_message(
        target[0], target[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
        it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, it.mission_type)


def to_item(m: Any) -> MissionItem:
    return MissionItem(seq=m.seq, frame=m.frame, command=m.command, current=m.current,
                       autocontinue=m.autocontinue, param1=m.param1, param2=m.param2,
                       param3=m.param3, param4=m.param4, x=m.x, y=m.y, z=m.z,
                       mission_type=m.mission_type)


class Gcs:
    """A ground station on 127.0.0.1:<ephemeral>: send messages, wait for matching ones."""

    def __init__(self, sysid: int = 245, compid: int = 190) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.port = self.sock.getsockname()[1]
        self.mav = M.MAVLink(None, sysid, compid)
        self.parser = M.MAVLink(None, 0, 0)
        self.parser.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self.log: list[Any] = []
        self._pending: list[Any] = []

    def close(self) -> None:
        self.sock.close()

    def rebind(self, port: int) -> None:
        """Listen on `port` instead (where a fixture's vehicle sends)."""
        self.sock.close()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.port = port

    def send(self, msg: Any, to: tuple[str, int] | None = None) -> None:
        self.send_raw(msg.pack(self.mav), to)

    def send_raw(self, data: bytes, to: tuple[str, int] | None = None) -> None:
        addr = to or self.peer
        assert addr is not None, "no vehicle address yet"
        self.sock.sendto(data, addr)

    def _read(self, timeout: float) -> list[Any]:
        r, _, _ = select.select([self.sock], [], [], max(timeout, 0.0))
        if not r:
            return []
        data, addr = self.sock.recvfrom(65535)
        if self.peer is None:
            self.peer = addr
        msgs = [m for m in (self.parser.parse_buffer(data) or [])
                if m.get_type() != "BAD_DATA"]
        self.log.extend(msgs)
        return msgs

    def wait(self, types: str | Iterable[str], timeout: float = 5.0,
             pred: Callable[[Any], bool] | None = None) -> Any:
        """The first message of one of `types` (matching pred) within timeout, else None."""
        want = {types} if isinstance(types, str) else set(types)
        end = time.monotonic() + timeout
        while True:
            for k, m in enumerate(self._pending):
                if m.get_type() in want and (pred is None or pred(m)):
                    del self._pending[:k + 1]
                    return m
            self._pending.clear()
            left = end - time.monotonic()
            if left <= 0:
                return None
            self._pending.extend(self._read(min(left, 0.2)))

    def collect(self, seconds: float) -> list[Any]:
        end = time.monotonic() + seconds
        out: list[Any] = list(self._pending)
        self._pending.clear()
        while time.monotonic() < end:
            out.extend(self._read(end - time.monotonic()))
        return out

    def command(self, sysid: int, command: int, *params: float, timeout: float = 3.0) -> Any:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(M.MAVLink_command_long_message(sysid, 1, command, 0, *p))
        return self.wait("COMMAND_ACK", timeout, lambda m: m.command == command)

    def upload(self, sysid: int, items: list[MissionItem], mission_type: int = 0,
               timeout: float = 10.0) -> Any:
        """Plain upload; returns the final MISSION_ACK (or None)."""
        self.send(M.MAVLink_mission_count_message(sysid, 1, len(items), mission_type, 0))
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.wait(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"),
                          end - time.monotonic())
            if m is None:
                return None
            if m.get_type() == "MISSION_ACK":
                return m
            self.send(item_msg(items[m.seq], (sysid, 1)))
        return None

    def download(self, sysid: int, mission_type: int = 0,
                 timeout: float = 10.0) -> tuple[list[MissionItem], Any] | None:
        self.send(M.MAVLink_mission_request_list_message(sysid, 1, mission_type))
        cnt = self.wait("MISSION_COUNT", timeout)
        if cnt is None:
            return None
        items: list[MissionItem] = []
        for seq in range(cnt.count):
            self.send(M.MAVLink_mission_request_int_message(sysid, 1, seq, mission_type))
            m = self.wait("MISSION_ITEM_INT", timeout, _seq_is(seq))
            if m is None:
                return None
            items.append(to_item(m))
        self.send(M.MAVLink_mission_ack_message(sysid, 1, 0, mission_type, 0))
        return items, cnt


def _seq_is(seq: int) -> Callable[[Any], bool]:
    return lambda m: bool(m.seq == seq)

