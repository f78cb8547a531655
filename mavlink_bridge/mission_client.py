"""GCS side of the mission microservice: upload, download, clear, set current.

Spec and timing: MAVLINK.md 1.3-1.5 (PX4), 1.6 and 10 (ArduPilot). Why our own client:
it has to survive a bad link (20 % loss each way plus duplication and reordering) where
MAVSDK's gives up (issue 4). The rules that make it robust:

* Re-send the pending message (MISSION_COUNT, the last item, a request) every
  `item_timeout` (250 ms) while the vehicle is silent. A step only fails after
  `max_retries` (5) whole `ack_timeout` periods (1500 ms each) without hearing anything
  from the vehicle for this transfer: MissionTimeout.
* Answer every MISSION_REQUEST_INT *and* legacy MISSION_REQUEST for a seq in range with
  MISSION_ITEM_INT (duplicated and stale requests get their item again; the vehicle drops
  items it does not expect).
* An ACCEPTED ack only ends an upload once the last item has been sent (a late duplicate
  of a previous transfer's ACK cannot end this one early).
* An error ack is final only if the vehicle does not go on requesting items within
  `ack_timeout` (PX4 answers a duplicated MISSION_COUNT with ERROR without resetting the
  transfer, MAVLINK.md 1.5; ArduPilot keeps going after an error ack, 1.6). Before the
  first request an error usually means the vehicle is still in a download whose final ACK
  was lost: we send it an ACK to end that, then MISSION_COUNT again.
* Final ACK lost: re-sending the last item makes PX4 re-send its ACK; if the vehicle stays
  silent for `ack_timeout`, we download the plan and compare (asking the vehicle, not
  failing).
* A download the vehicle aborts (PX4 aborts on an unexpected request) or abandons (a
  duplicated ACK ended it) is restarted from MISSION_REQUEST_LIST after `ack_timeout` of
  silence; a phantom upload the vehicle started from a stale MISSION_COUNT is cancelled.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from mavlink_bridge.connection import MavConnection
from mavlink_bridge.dialect import mavlink
from mission_planner.autopilot_storage import ArdupilotRejection, autopilot_name, stored_item
from mission_planner.mission_items import (
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    MISSION_TYPE_MISSION,
    MissionItem,
)

log = logging.getLogger(__name__)

Progress = Callable[[int, int], None]

MAV_MISSION_ACCEPTED = 0
MAV_MISSION_ERROR = 1
MAV_MISSION_OPERATION_CANCELLED = 15
MAV_CMD_DO_SET_MISSION_CURRENT = 224
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_UNSUPPORTED = 3
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
_MISSION_TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally", 255: "all"}
_GLOBAL_FRAMES = {FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT,
                  FRAME_GLOBAL_RELATIVE_ALT_INT, 10, 11}


def _enum_name(enum: str, value: int) -> str:
    entry = mavlink.enums.get(enum, {}).get(value)
    return str(entry.name) if entry is not None else f"{enum}({value})"


def mission_result_name(value: int) -> str:
    """MAV_MISSION_RESULT name of a MISSION_ACK type, e.g. 'MAV_MISSION_NO_SPACE'."""
    return _enum_name("MAV_MISSION_RESULT", value)


class MissionError(Exception):
    """A mission transfer did not succeed."""


class MissionTransferError(MissionError):
    """The vehicle refused: `result_name` is the MAV_MISSION_RESULT (or MAV_RESULT) name."""

    def __init__(self, operation: str, result: int, result_name: str) -> None:
        super().__init__(f"{operation}: vehicle answered {result_name}")
        self.operation = operation
        self.result = result
        self.result_name = result_name


class MissionTimeout(MissionError):
    """The vehicle stopped answering."""


class MissionVerifyError(MissionError):
    """The plan on the vehicle differs from the one sent."""

    def __init__(self, differences: list[str]) -> None:
        super().__init__("plan on the vehicle differs: " + "; ".join(differences[:3])
                         + (f" (+{len(differences) - 3} more)" if len(differences) > 3 else ""))
        self.differences = differences


@dataclass(frozen=True)
class MissionTiming:
    """MAVLINK.md 1.4: the spec's recommended values (QGC uses the same)."""

    item_timeout: float = 0.25
    ack_timeout: float = 1.5
    max_retries: int = 5


@dataclass
class TransferStats:
    resends: int = 0
    answered_requests: int = 0
    stale: int = 0
    error_acks_ignored: int = 0
    download_restarts: int = 0
    recovered_by_download: int = 0


@dataclass(frozen=True)
class UploadResult:
    count: int
    mission_type: int
    opaque_id: int
    recovered: bool = False
    """True if the final ACK never came and a download proved the upload complete."""


@dataclass
class _Retry:
    """Re-send timer plus the silence budget of one step (see module docstring)."""

    client: MissionClient
    what: str
    resend: Callable[[], None]
    last_send: float = 0.0
    window_start: float = 0.0
    windows: int = 0
    heard_any: bool = False

    def __post_init__(self) -> None:
        now = self.client.conn.now()
        self.last_send = self.window_start = now

    def sent(self) -> None:
        self.last_send = self.client.conn.now()

    def heard(self) -> None:
        self.window_start = self.client.conn.now()
        self.windows = 0
        self.heard_any = True

    @property
    def due(self) -> float:
        return self.last_send + self.client.timing.item_timeout

    def silent_for(self) -> float:
        return self.client.conn.now() - self.window_start

    def tick(self) -> None:
        """Call when `due` has passed: maybe give up, else re-send."""
        t = self.client.timing
        now = self.client.conn.now()
        if now - self.window_start >= t.ack_timeout:
            self.windows += 1
            self.window_start = now
            if self.windows >= t.max_retries:
                raise MissionTimeout(
                    f"{self.what}: no answer from system {self.client.target_system} "
                    f"after {t.max_retries} retries of {t.ack_timeout:g} s")
        self.resend()
        self.client.stats.resends += 1
        self.sent()


@dataclass
class MissionClient:
    """Mission/fence/rally transfers with one vehicle over a MavConnection."""

    conn: MavConnection
    target_system: int
    target_component: int = 1
    timing: MissionTiming = field(default_factory=MissionTiming)
    stats: TransferStats = field(default_factory=TransferStats)
    autopilot: int | None = None
    """MAV_AUTOPILOT of the target, from its HEARTBEATs (3 = ArduPilot: seq 0 is home)."""

    @property
    def is_ardupilot(self) -> bool:
        return self.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA

    # ---------------------------------------------------------------- plumbing

    def _is_for_us(self, msg: Any) -> bool:
        if msg.get_srcSystem() != self.target_system:
            return False
        if self.target_component and msg.get_srcComponent() != self.target_component:
            return False
        ts = getattr(msg, "target_system", None)
        return ts is None or ts in (0, self.conn.system_id)

    def _next(self, deadline: float, types: frozenset[str]) -> Any | None:
        """Next message of `types` from the target before `deadline` (None at deadline)."""
        while True:
            remaining = deadline - self.conn.now()
            if remaining <= 0:
                return None
            msg = self.conn.recv(remaining)
            if msg is None:
                return None
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.get_srcSystem() == self.target_system:
                self.autopilot = int(msg.autopilot)
            elif kind in types and self._is_for_us(msg):
                return msg

    def _ack(self, mission_type: int, result: int) -> None:
        self.conn.mav.mission_ack_send(self.target_system, self.target_component, result,
                                       mission_type, 0)

    def _send_item(self, item: MissionItem) -> None:
        self.conn.mav.mission_item_int_send(
            self.target_system, self.target_component, item.seq, item.frame, item.command,
            item.current, item.autocontinue, item.param1, item.param2, item.param3,
            item.param4, item.x, item.y, item.z, item.mission_type)

    # ---------------------------------------------------------------- upload

    def upload(self, items: Sequence[MissionItem], mission_type: int | None = None,
               progress: Progress | None = None) -> UploadResult:
        """Upload `items` (seq 0..n-1) as the plan of `mission_type` (default: the items')."""
        mtype = _plan_type(items, mission_type)
        plan = [replace(it, mission_type=mtype) for it in items]
        for i, it in enumerate(plan):
            if it.seq != i:
                raise ValueError(f"item {i} has seq {it.seq}: renumber the plan first")
        n = len(plan)
        what = f"{_MISSION_TYPE_NAMES.get(mtype, mtype)} upload"
        types = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK",
                           "MISSION_COUNT"})

        def send_count() -> None:
            self.conn.mav.mission_count_send(self.target_system, self.target_component, n,
                                             mtype, 0)

        state = {"last": send_count}
        retry = _Retry(self, what, lambda: state["last"]())
        send_count()
        retry.sent()
        requested = -1
        sent_last = n == 0
        pending_error: tuple[int, float] | None = None
        confirms = 0
        if progress:
            progress(0, n)
        while True:
            deadline = retry.due if pending_error is None else min(retry.due, pending_error[1])
            msg = self._next(deadline, types)
            now = self.conn.now()
            if msg is None:
                if pending_error is not None and now >= pending_error[1]:
                    raise MissionTransferError(what, pending_error[0],
                                               mission_result_name(pending_error[0]))
                if now >= retry.due:
                    if sent_last and n and retry.silent_for() >= self.timing.ack_timeout:
                        confirms += 1
                        held = self._confirm_by_download(plan, mtype)
                        if held:
                            self.stats.recovered_by_download += 1
                            if progress:
                                progress(n, n)
                            return UploadResult(n, mtype, 0, recovered=True)
                        if held is False:
                            raise MissionTimeout(f"{what}: no final MISSION_ACK and the "
                                                 "vehicle holds a different plan")
                        if confirms >= self.timing.max_retries:
                            raise MissionTimeout(f"{what}: no final MISSION_ACK and the plan "
                                                 "could not be downloaded to check it")
                        retry.heard()
                    retry.tick()
                continue
            if getattr(msg, "mission_type", 0) != mtype:
                self.stats.stale += 1
                continue
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                seq = int(msg.seq)
                if not 0 <= seq < n:
                    self.stats.stale += 1
                    continue
                retry.heard()
                pending_error = None
                item = plan[seq]
                self._send_item(item)
                state["last"] = lambda it=item: self._send_item(it)  # type: ignore[misc]
                retry.sent()
                self.stats.answered_requests += 1
                if seq > requested:
                    requested = seq
                    if progress:
                        progress(seq, n)
                if seq == n - 1:
                    sent_last = True
            elif kind == "MISSION_ACK":
                result = int(msg.type)
                if result == MAV_MISSION_ACCEPTED:
                    if sent_last:
                        if progress:
                            progress(n, n)
                        return UploadResult(n, mtype, int(getattr(msg, "opaque_id", 0) or 0))
                    self.stats.stale += 1
                    continue
                retry.heard()
                if pending_error is None:
                    pending_error = (result, now + self.timing.ack_timeout)
                if requested < 0:
                    # probably a download whose final ACK got lost: end it, then re-count
                    self._ack(mtype, MAV_MISSION_OPERATION_CANCELLED)
                    state["last"] = send_count
                self.stats.error_acks_ignored += 1
            # a MISSION_COUNT from the vehicle during an upload is a stale duplicate

    def _confirm_by_download(self, plan: list[MissionItem], mtype: int) -> bool | None:
        """Final ACK lost: does the vehicle hold `plan` now? None if it cannot be told."""
        log.info("no final MISSION_ACK; downloading to check the upload")
        try:
            got = self.download(mtype)
        except MissionError as exc:
            log.info("check download failed: %s", exc)
            return None
        return not compare_plans(plan, got, skip_home=self.is_ardupilot and mtype == 0,
                                 autopilot=autopilot_name(self.autopilot))

    # ---------------------------------------------------------------- download

    def download(self, mission_type: int = MISSION_TYPE_MISSION,
                 progress: Progress | None = None) -> list[MissionItem]:
        """The vehicle's plan of `mission_type` (items as the vehicle reports them)."""
        what = f"{_MISSION_TYPE_NAMES.get(mission_type, mission_type)} download"
        pace = 0.0
        for attempt in range(self.timing.max_retries + 1):
            try:
                return self._download_once(mission_type, what, progress, pace)
            except _Restart:
                self.stats.download_restarts += 1
                # PX4 aborts when a duplicate of an old request arrives late: leave the
                # link time to deliver duplicates before asking for the next item
                pace = min(0.05, max(0.005, 2 * pace))
                log.debug("%s aborted by the vehicle, restart %d", what, attempt + 1)
        raise MissionTimeout(f"{what}: the vehicle aborted it {self.timing.max_retries + 1} "
                             "times")

    def _download_once(self, mtype: int, what: str, progress: Progress | None,
                       pace: float) -> list[MissionItem]:
        types = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK",
                           "MISSION_REQUEST_INT", "MISSION_REQUEST"})
        mav = self.conn.mav

        def send_list() -> None:
            mav.mission_request_list_send(self.target_system, self.target_component, mtype)

        state: dict[str, Callable[[], None]] = {"last": send_list}
        retry = _Retry(self, what, lambda: state["last"]())
        send_list()
        retry.sent()
        count: int | None = None
        items: list[MissionItem] = []
        while True:
            msg = self._next(retry.due, types)
            if msg is None:
                if count is not None and retry.silent_for() >= self.timing.ack_timeout:
                    # e.g. a duplicated ACK ended the vehicle's side: ask again from 0
                    raise _Restart()
                retry.tick()
                continue
            kind = msg.get_type()
            if getattr(msg, "mission_type", 0) != mtype:
                self.stats.stale += 1
                continue
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                # the vehicle thinks an upload is running (a stale MISSION_COUNT): cancel it
                self._ack(mtype, MAV_MISSION_OPERATION_CANCELLED)
                continue
            if kind == "MISSION_ACK":
                if int(msg.type) != MAV_MISSION_ACCEPTED and count is not None:
                    raise _Restart()
                self.stats.stale += 1
                continue
            if kind == "MISSION_COUNT":
                if count is not None:
                    self.stats.stale += 1
                    continue
                retry.heard()
                count = int(msg.count)
                if progress:
                    progress(0, count)
                if count == 0:
                    self._ack(mtype, MAV_MISSION_ACCEPTED)
                    return []
                state["last"] = self._requester(0, mtype)
                state["last"]()
                retry.sent()
                continue
            # MISSION_ITEM_INT / MISSION_ITEM
            if count is None or int(msg.seq) != len(items):
                self.stats.stale += 1
                continue
            retry.heard()
            items.append(_item_from_msg(msg, mtype))
            if progress:
                progress(len(items), count)
            if len(items) == count:
                # if this ACK is lost the vehicle stays in its download until its own
                # timeout; the next upload's error path releases it (see upload)
                self._ack(mtype, MAV_MISSION_ACCEPTED)
                return items
            if pace > 0:
                self._next(self.conn.now() + pace, frozenset())  # drain, discard
            state["last"] = self._requester(len(items), mtype)
            state["last"]()
            retry.sent()

    def _requester(self, seq: int, mtype: int) -> Callable[[], None]:
        def send() -> None:
            self.conn.mav.mission_request_int_send(self.target_system, self.target_component,
                                                   seq, mtype)
        return send

    # ---------------------------------------------------------------- clear / current

    def clear(self, mission_type: int = MISSION_TYPE_MISSION) -> None:
        """MISSION_CLEAR_ALL for one plan type (or 255 = all)."""
        what = f"{_MISSION_TYPE_NAMES.get(mission_type, mission_type)} clear"

        def send() -> None:
            self.conn.mav.mission_clear_all_send(self.target_system, self.target_component,
                                                 mission_type)

        retry = _Retry(self, what, send)
        send()
        retry.sent()
        while True:
            msg = self._next(retry.due, frozenset({"MISSION_ACK"}))
            if msg is None:
                retry.tick()
                continue
            mt = getattr(msg, "mission_type", 0)
            if mt != mission_type and not (mission_type == 255 and mt == 0):
                continue
            result = int(msg.type)
            if result == MAV_MISSION_ACCEPTED:
                return
            raise MissionTransferError(what, result, mission_result_name(result))

    def set_current(self, seq: int) -> None:
        """Make item `seq` current: MAV_CMD_DO_SET_MISSION_CURRENT, falling back to the
        legacy MISSION_SET_CURRENT (MAVLINK.md 1.3, 1.7); done when the vehicle ACKs the
        command or reports MISSION_CURRENT(seq)."""
        what = f"set current item {seq}"
        confirmation = {"n": 0}
        mav = self.conn.mav

        def send_cmd() -> None:
            mav.command_long_send(self.target_system, self.target_component,
                                  MAV_CMD_DO_SET_MISSION_CURRENT, confirmation["n"] % 256,
                                  float(seq), 0, 0, 0, 0, 0, 0)
            confirmation["n"] += 1

        def send_legacy() -> None:
            mav.mission_set_current_send(self.target_system, self.target_component, seq)

        state = {"last": send_cmd}
        retry = _Retry(self, what, lambda: state["last"]())
        send_cmd()
        retry.sent()
        types = frozenset({"COMMAND_ACK", "MISSION_CURRENT"})
        while True:
            msg = self._next(retry.due, types)
            if msg is None:
                if state["last"] is send_cmd and confirmation["n"] >= 3:
                    state["last"] = send_legacy  # e.g. MAVSDK's server never ACKs it
                retry.tick()
                continue
            if msg.get_type() == "MISSION_CURRENT":
                if int(msg.seq) == seq:
                    return
                continue
            if int(msg.command) != MAV_CMD_DO_SET_MISSION_CURRENT:
                continue
            retry.heard()
            result = int(msg.result)
            if result == MAV_RESULT_ACCEPTED:
                return
            if result == MAV_RESULT_UNSUPPORTED:
                state["last"] = send_legacy
                send_legacy()
                retry.sent()
                continue
            if result in (1, 5):  # TEMPORARILY_REJECTED / IN_PROGRESS: try again later
                continue
            raise MissionTransferError(what, result, _enum_name("MAV_RESULT", result))


class _Restart(Exception):
    """The vehicle aborted a download: start it again."""


def _plan_type(items: Sequence[MissionItem], mission_type: int | None) -> int:
    if mission_type is not None:
        return mission_type
    kinds = {it.mission_type for it in items}
    if len(kinds) > 1:
        raise ValueError(f"items of several mission types {sorted(kinds)}: upload them apart")
    return kinds.pop() if kinds else MISSION_TYPE_MISSION


def _item_from_msg(msg: Any, mtype: int) -> MissionItem:
    """MissionItem from MISSION_ITEM_INT, or from a legacy float MISSION_ITEM (PX4 in float
    mode answers with those, MAVLINK.md 1.5)."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        if int(msg.frame) in _GLOBAL_FRAMES:
            x, y = round(float(x) * 1e7), round(float(y) * 1e7)
        else:
            x, y = round(float(x) * 1e4), round(float(y) * 1e4)
    return MissionItem(seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
                       current=int(msg.current), autocontinue=int(msg.autocontinue),
                       param1=float(msg.param1), param2=float(msg.param2),
                       param3=float(msg.param3), param4=float(msg.param4), x=int(x), y=int(y),
                       z=float(msg.z), mission_type=mtype)


def compare_plans(sent: Sequence[MissionItem], got: Sequence[MissionItem],
                  skip_home: bool = False, rel_tol: float = 1e-6,
                  abs_tol: float = 1e-3, autopilot: str | None = None) -> list[str]:
    """Differences between an uploaded and a downloaded plan ([] = same).

    `current` is not compared (on download it marks the vehicle's current item). Floats
    are compared with a tolerance (ArduPilot rounds stored values, docs/missions.md), NaN
    equals NaN. `skip_home` ignores seq 0 (ArduPilot overwrites it with home). With
    `autopilot` ("px4" / "ardupilot", as the vehicle's HEARTBEAT tells) both sides are
    compared in that autopilot's stored form (mission_planner/autopilot_storage.py): what
    it keeps of each item, not what was sent.
    """
    if autopilot is not None:
        sent = [_stored(it, autopilot) for it in sent]
        got = [_stored(it, autopilot) for it in got]
    diffs: list[str] = []
    if len(sent) != len(got):
        diffs.append(f"{len(sent)} items sent, {len(got)} on the vehicle")
    for a, b in zip(sent, got, strict=False):
        if skip_home and a.seq == 0:
            continue
        for name in ("seq", "frame", "command", "autocontinue", "x", "y", "mission_type"):
            if getattr(a, name) != getattr(b, name):
                diffs.append(f"item {a.seq} {name}: sent {getattr(a, name)}, "
                             f"vehicle has {getattr(b, name)}")
        for name in ("param1", "param2", "param3", "param4", "z"):
            fa, fb = float(getattr(a, name)), float(getattr(b, name))
            same = (math.isnan(fa) and math.isnan(fb)) or math.isclose(
                fa, fb, rel_tol=rel_tol, abs_tol=abs_tol)
            if not same:
                diffs.append(f"item {a.seq} {name}: sent {fa:g}, vehicle has {fb:g}")
    return diffs


def _stored(item: MissionItem, autopilot: str) -> MissionItem:
    try:
        return stored_item(item, autopilot)
    except ArdupilotRejection:
        return item  # the vehicle refused it: compared as is, so the difference shows
