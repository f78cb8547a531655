"""GCS side of the mission microservice: upload, download, clear, set current.

Spec and timing: docs/protocol.md#sequences, docs/protocol.md#px4-vehicle-side,
docs/protocol.md#ardupilot-vehicle-side; docs/protocol.md
("Transfer timing"). Why our own client: it has to survive a bad link (20 % loss each
way plus duplication and reordering) where MAVSDK's gives up, and it has to be quick
there. The rules that make it so:

* Timing adapts to the link (mavlink_bridge.rtt): every answered request gives a
  round-trip sample (never a re-sent one); the pending message (MISSION_COUNT, the last
  item, a request) is re-sent after RTO = SRTT + 4 RTTVAR, kept between
  `MissionTiming.min_timeout` and the spec's 1.5 s (`ack_timeout`); from the third
  timeout in a row each re-send doubles the RTO until the vehicle answers again, so one
  message is in flight at a time and a dead link is never flooded. A step only fails
  after `max_retries` whole `ack_timeout` periods without hearing anything from the
  vehicle for this transfer: MissionTimeout.
* Answer every MISSION_REQUEST_INT *and* legacy MISSION_REQUEST for a seq in range with
  MISSION_ITEM_INT (duplicated and stale requests get their item again; the vehicle drops
  items it does not expect). A timed-out item is re-sent together with the next one, in
  case it was the vehicle's request that got lost.
* An ACCEPTED ack only ends an upload once the last item has been sent (a late duplicate
  of a previous transfer's ACK cannot end this one early).
* An error ack is final only if the vehicle does not go on requesting items within a
  settling time (PX4 answers a duplicated MISSION_COUNT with ERROR without resetting the
  transfer, docs/protocol.md#px4-vehicle-side; ArduPilot keeps going after an error ack, 1.6).
  An error before the first request that the re-sent MISSION_COUNT gets again means the
  vehicle is still in a download whose final ACK was lost: we send it an ACK to end that,
  then MISSION_COUNT again once a delayed copy of that ACK can no longer overtake it.
* Final ACK lost: re-sending the last item makes PX4 re-send its ACK; if the vehicle does
  not answer a few re-sends, we download the plan and compare (asking the vehicle, not
  failing).
* The vehicle gave up (its own timeout, a final error ack such as MAV_MISSION_ERROR, or
  the check download shows it does not hold the plan): the whole upload starts over, at
  most `max_restarts` times. Refusals about the content (NO_SPACE, UNSUPPORTED_FRAME,
  INVALID_PARAM...) are reported at once: sending the same plan again cannot help.
* A download the vehicle aborts (PX4 aborts on an unexpected request) or abandons (a
  duplicated ACK ended it) is restarted from MISSION_REQUEST_LIST after a few unanswered
  re-sends; a phantom upload the vehicle started from a stale MISSION_COUNT is cancelled.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from mavlink_bridge.connection import MavConnection
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.rtt import RttEstimator
from mission_planner.autopilot_storage import ArdupilotRejection, autopilot_name, stored_item
from mission_planner.mission_items import (
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    MISSION_TYPE_ALL,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_NAMES,
    MissionItem,
)

log = logging.getLogger(__name__)

Progress = Callable[[int, int], None]

# results after which the same plan sent again may well succeed (the vehicle lost track)
_RESTARTABLE = frozenset({mavlink.MAV_MISSION_ERROR, mavlink.MAV_MISSION_INVALID_SEQUENCE,
                          mavlink.MAV_MISSION_OPERATION_CANCELLED})
_CONFIRM_AFTER = 3
"""Unanswered re-sends of the last item before the upload is checked by a download."""
_RESTART_AFTER = 4
"""Unanswered re-sends of a download request (or an upload item) before the transfer
starts over ..."""
_GIVEN_UP_S = 1.0
"""... provided, for an upload, the vehicle was silent this long: a vehicle still in the
transfer re-requests on its own every 250 ms (PX4) or 500 ms (MAVSDK),
docs/protocol.md#timeouts-and-retries.
A download (where the vehicle only answers) waits `_DOWNLOAD_GIVEN_UP` ack timeouts."""
_DOWNLOAD_GIVEN_UP = 2.0
"""Ack timeouts (2 x 1.5 s) of silence before a download starts over from item 0:
starting a long download over costs far more than waiting, and at 36 % failed
exchanges (20 % loss each way) a run of unanswered re-sends lasting 1.5 s happened
about once per 500-item download, although the vehicle was still in it."""
WAIT_SLICE_S = 0.1
"""Seconds: a transfer waiting for the vehicle calls `MissionClient.while_waiting` at
least this often."""
_MISSION_TYPE_NAMES = {**{v: k for k, v in MISSION_TYPE_NAMES.items()}, MISSION_TYPE_ALL: "all"}
_GLOBAL_FRAMES = {FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT,
                  FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT,
                  FRAME_GLOBAL_TERRAIN_ALT_INT}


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


@dataclass(frozen=True)
class MissionTiming:
    """Timer bounds; the spec recommends 250 ms per item, 1.5 s, 5 retries
    (docs/protocol.md#timeouts-and-retries).

    item_timeout: re-send timeout before the first round trip is measured.
    min_timeout: floor of the adaptive re-send timeout.
    ack_timeout: its ceiling, and the unit of the silence budget (max_retries of them).
    max_restarts: whole-transfer restarts after the vehicle gave up on one.
    free_timeouts: timeouts in a row at the same RTO before it doubles (mavlink_bridge.rtt).
    reorder_hold: least wait, after the last copy of a re-sent download request, before
        the next request (MissionClient._hold): longer than the link delays a reordered
        packet (30 ms on the benchmark's proxy); 0 = the RTO alone.
    """

    item_timeout: float = 0.25
    ack_timeout: float = 1.5
    max_retries: int = 5
    min_timeout: float = 0.015
    max_restarts: int = 3
    reorder_hold: float = 0.04
    free_timeouts: int = 2

    def estimator(self) -> RttEstimator:
        return RttEstimator(initial=self.item_timeout, floor=self.min_timeout,
                            ceiling=self.ack_timeout, free_timeouts=self.free_timeouts)


@dataclass
class TransferStats:
    resends: int = 0
    answered_requests: int = 0
    stale: int = 0
    error_acks_ignored: int = 0
    download_restarts: int = 0
    upload_restarts: int = 0
    recovered_by_download: int = 0
    speculative_items: int = 0
    waited_s: float = 0.0
    """Seconds spent waiting for answers that did not come (one RTO per timeout)."""
    holds: int = 0
    hold_s: float = 0.0
    """Download requests held back after a re-sent one (MissionClient._hold), and how long."""


@dataclass(frozen=True)
class UploadResult:
    count: int
    mission_type: int
    opaque_id: int
    recovered: bool = False
    """True if the final ACK never came and a download proved the upload complete."""


@dataclass
class _Retry:
    """Re-send timer, round-trip sampling and silence budget of one step (module docstring).

    `sent(fresh=True)` marks a new message whose answer may be timed; `heard(sample=True)`
    is that answer (sampled unless the message had to be re-sent: Karn's rule).
    `sent(fresh=False)` is the same message again (e.g. an item answering the vehicle's
    re-request): its answer is ambiguous as well, so it gives no sample.
    """

    client: MissionClient
    what: str
    resend: Callable[[], None]
    last_send: float = 0.0
    first_send: float = 0.0
    resent: bool = False
    window_start: float = 0.0
    windows: int = 0
    unanswered: int = 0
    heard_any: bool = False
    heard_at: float = 0.0
    """When the vehicle last answered (or the step started)."""
    not_before: float = 0.0
    """No re-send before this time (MissionClient._upload_once: after a cancel)."""

    def __post_init__(self) -> None:
        now = self.client.conn.now()
        self.last_send = self.first_send = self.window_start = self.heard_at = now

    def sent(self, fresh: bool = True) -> None:
        now = self.client.conn.now()
        self.last_send = now
        if fresh:
            self.first_send = now
            self.resent = False
        else:
            self.resent = True

    def heard(self, sample: bool = False) -> None:
        now = self.client.conn.now()
        if sample and not self.resent:
            self.client.rtt.sample(now - self.first_send)
        else:
            self.client.rtt.answered()
        self.window_start = self.heard_at = now
        self.windows = 0
        self.unanswered = 0
        self.heard_any = True

    @property
    def due(self) -> float:
        return max(self.last_send + self.client.rtt.rto, self.not_before)

    def give_up_at(self, silence: float, armed: bool = True) -> float:
        """When the transfer counts as abandoned by the vehicle: `_RESTART_AFTER` unanswered
        re-sends and `silence` seconds without an answer (inf while not `armed`). Waited
        for as a deadline of its own: a backed-off RTO would otherwise overshoot it by
        up to a whole second."""
        if not armed or self.unanswered < _RESTART_AFTER:
            return math.inf
        return self.heard_at + silence

    def tick(self) -> None:
        """Call when `due` has passed: maybe give up, else back off and re-send."""
        t = self.client.timing
        now = self.client.conn.now()
        if now - self.window_start >= t.ack_timeout:
            self.windows += 1
            self.window_start = now
            if self.windows >= t.max_retries:
                raise MissionTimeout(
                    f"{self.what}: no answer from system {self.client.target_system} "
                    f"after {t.max_retries} retries of {t.ack_timeout:g} s")
        self.client.rtt.timed_out()
        self.resend()
        self.client.stats.resends += 1
        self.client.stats.waited_s += now - self.last_send
        self.resent = True
        self.unanswered += 1
        self.last_send = now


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
    rtt: RttEstimator = field(init=False)
    """Round-trip estimate of the link, kept across transfers."""
    while_waiting: Callable[[], None] | None = None
    """Called at least every WAIT_SLICE_S while a transfer waits for the vehicle: a
    transfer over a bad link can take tens of seconds, in which the caller may have other
    links to keep served (the daemon's swarm digests). It must not use this client."""
    _last_download_type: int | None = field(init=False, default=None)
    """Plan type of the last download we closed (its final ACK may have been lost)."""

    def __post_init__(self) -> None:
        self.rtt = self.timing.estimator()

    @property
    def is_ardupilot(self) -> bool:
        return self.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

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
            now = self.conn.now()
            remaining = deadline - now
            if remaining <= 0:
                return None
            wait = remaining
            if self.while_waiting is not None:
                self.while_waiting()
                wait = min(remaining, WAIT_SLICE_S)
            msg = self.conn.recv(wait)
            if msg is None:
                if wait < remaining and self.conn.now() - now >= 0.5 * wait:
                    continue  # only the slice ran out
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
        """Upload `items` (seq 0..n-1) as the plan of `mission_type` (default: the items').

        Parameters
        ----------
        items : the plan, numbered 0..n-1.
        mission_type : MAV_MISSION_TYPE (default: the items' own).
        progress : called with (items sent so far, n).

        Returns
        -------
        UploadResult with the vehicle's opaque id (0 if it has none).

        Raises
        ------
        MissionTransferError : the vehicle refused the plan (or kept failing it).
        MissionTimeout : the vehicle stopped answering, or kept giving up.
        ValueError : items not numbered 0..n-1, or of several mission types.
        """
        mtype = _plan_type(items, mission_type)
        plan = [replace(it, mission_type=mtype) for it in items]
        for i, it in enumerate(plan):
            if it.seq != i:
                raise ValueError(f"item {i} has seq {it.seq}: renumber the plan first")
        what = f"{_MISSION_TYPE_NAMES.get(mtype, mtype)} upload"
        restart = _Restart("")
        for attempt in range(self.timing.max_restarts + 1):
            if attempt:
                self.stats.upload_restarts += 1
                log.info("%s: %s; starting over (%d/%d)", what, restart.reason, attempt,
                         self.timing.max_restarts)
            try:
                return self._upload_once(plan, mtype, what, progress)
            except _Restart as exc:
                restart = exc
        message = f"{what}: {restart.reason} ({self.timing.max_restarts} restarts)"
        if restart.result is not None:
            raise MissionTransferError(message, restart.result,
                                       mission_result_name(restart.result))
        raise MissionTimeout(message)

    def _upload_once(self, plan: list[MissionItem], mtype: int, what: str,
                     progress: Progress | None) -> UploadResult:
        """One MISSION_COUNT .. final ACK exchange; _Restart when the vehicle gave up."""
        n = len(plan)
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
        last_sent_seq = -1
        sent_ahead = [-1]
        sent_last = n == 0
        pending_error: tuple[int, float] | None = None
        first_error_at: float | None = None
        confirms = 0
        if progress:
            progress(0, n)
        while True:
            deadline = retry.due if pending_error is None else min(retry.due, pending_error[1])
            give_up = retry.give_up_at(_GIVEN_UP_S, not sent_last and retry.heard_any)
            msg = self._next(min(deadline, give_up), types)
            now = self.conn.now()
            if msg is None:
                if pending_error is not None and now >= pending_error[1]:
                    result = pending_error[0]
                    if sent_last and n:
                        held = self._confirm_by_download(plan, mtype)
                        if held:
                            return self._recovered(n, mtype, progress)
                    if result in _RESTARTABLE:
                        raise _Restart(f"vehicle answered {mission_result_name(result)}",
                                       result)
                    raise MissionTransferError(what, result, mission_result_name(result))
                if now >= give_up:
                    # e.g. a stale item of another plan type made it abort this one
                    raise _Restart("the vehicle stopped requesting items")
                if now >= retry.due:
                    if (sent_last and n and pending_error is None
                            and retry.unanswered >= _CONFIRM_AFTER):
                        confirms += 1
                        held = self._confirm_by_download(plan, mtype)
                        if held:
                            return self._recovered(n, mtype, progress)
                        if held is False:
                            raise _Restart("no final MISSION_ACK and the vehicle holds a "
                                           "different plan")
                        if confirms >= self.timing.max_retries:
                            raise MissionTimeout(f"{what}: no final MISSION_ACK and the plan "
                                                 "could not be downloaded to check it")
                        retry.heard()
                    retry.tick()
                sent_last = sent_last or sent_ahead[0] == n - 1
                continue
            kind = msg.get_type()
            other = int(getattr(msg, "mission_type", 0))
            if other != mtype:
                self.stats.stale += 1
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and requested < 0:
                    # a phantom upload from one of our stale MISSION_COUNTs: cancel it.
                    # Once the vehicle asks for our items it is in our upload, and such a
                    # request is a late copy: a cancel would end our upload (PX4 takes a
                    # CANCELLED of any plan type during an upload)
                    self._ack(other, mavlink.MAV_MISSION_OPERATION_CANCELLED)
                    retry.not_before = now + self._hold()
                continue
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                seq = int(msg.seq)
                if not 0 <= seq < n:
                    self.stats.stale += 1
                    continue
                retry.heard(sample=seq == requested + 1)
                pending_error = None
                self._send_item(plan[seq])
                state["last"] = self._item_resender(plan, seq, sent_ahead)
                retry.sent(fresh=seq != last_sent_seq)
                last_sent_seq = seq
                self.stats.answered_requests += 1
                if seq > requested:
                    requested = seq
                    if progress:
                        progress(seq, n)
                if seq == n - 1:
                    sent_last = True
            elif kind == "MISSION_ACK":
                result = int(msg.type)
                if result == mavlink.MAV_MISSION_ACCEPTED:
                    if sent_last:
                        retry.heard(sample=True)
                        if progress:
                            progress(n, n)
                        return UploadResult(n, mtype, int(getattr(msg, "opaque_id", 0) or 0))
                    self.stats.stale += 1
                    continue
                retry.heard()
                if pending_error is None:
                    pending_error = (result, now + self._settle_time())
                if requested < 0 and first_error_at is None:
                    # a late copy of the previous upload's last item, refused by a vehicle
                    # already in this upload, or a download whose final ACK got lost: the
                    # re-sent MISSION_COUNT tells which
                    first_error_at = now
                elif first_error_at is not None and requested < 0 \
                        and retry.last_send > first_error_at:
                    # refused again: a download whose final ACK got lost. End it (the
                    # vehicle only takes an ACK of that download's plan type), then re-count
                    for t in dict.fromkeys((mtype, self._last_download_type)):
                        if t is not None:
                            self._ack(t, mavlink.MAV_MISSION_OPERATION_CANCELLED)
                    state["last"] = send_count
                    # a delayed copy of a cancel reaching the vehicle after the next
                    # MISSION_COUNT would end that upload: let the copies arrive first
                    retry.not_before = now + self._hold()
                self.stats.error_acks_ignored += 1
            # a MISSION_COUNT from the vehicle during an upload is a stale duplicate

    def _item_resender(self, plan: list[MissionItem], seq: int,
                       sent_ahead: list[int]) -> Callable[[], None]:
        """Re-send after a timeout: item `seq` and, unless it is the last, item seq + 1.

        Either our item or the vehicle's next request was lost; the vehicle drops the
        item it does not expect (PX4 silently, mavlink.io: out-of-sequence items are
        recoverable), so sending both saves a lost request the vehicle's own re-request
        period (250 ms on PX4). Still one exchange at a time, backed off like any re-send.
        `sent_ahead[0]` records the highest seq sent that way (the last item sent ahead
        lets the final ACK end the upload).
        """
        def resend() -> None:
            self._send_item(plan[seq])
            if seq + 1 < len(plan):
                self._send_item(plan[seq + 1])
                self.stats.speculative_items += 1
                sent_ahead[0] = max(sent_ahead[0], seq + 1)
        return resend

    def _settle_time(self) -> float:
        """How long an error ack waits for the vehicle to go on requesting: longer than a
        vehicle's own re-request period (PX4 250 ms, MAVSDK 500 ms) and a few RTOs."""
        return min(self.timing.ack_timeout, max(0.75, 3 * self.rtt.base))

    def _recovered(self, n: int, mtype: int, progress: Progress | None) -> UploadResult:
        self.stats.recovered_by_download += 1
        if progress:
            progress(n, n)
        return UploadResult(n, mtype, 0, recovered=True)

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
            except _Restart as exc:
                self.stats.download_restarts += 1
                # PX4 aborts when a duplicate of an old request arrives late: leave the
                # link time to deliver duplicates before asking for the next item
                pace = min(0.05, max(0.005, 2 * pace))
                log.info("%s: %s; restart %d", what, exc.reason, attempt + 1)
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
            give_up = retry.give_up_at(_DOWNLOAD_GIVEN_UP * self.timing.ack_timeout,
                                       count is not None)
            msg = self._next(min(retry.due, give_up), types)
            if msg is None:
                if self.conn.now() >= give_up:
                    # e.g. a duplicated ACK ended the vehicle's side: ask again from 0
                    raise _Restart(f"the vehicle stopped answering requests at item "
                                   f"{len(items)} of {count}")
                if self.conn.now() >= retry.due:
                    retry.tick()
                continue
            kind = msg.get_type()
            if getattr(msg, "mission_type", 0) != mtype:
                self.stats.stale += 1
                continue
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                # the vehicle thinks an upload is running (a stale MISSION_COUNT): cancel it
                self._ack(mtype, mavlink.MAV_MISSION_OPERATION_CANCELLED)
                continue
            if kind == "MISSION_ACK":
                if int(msg.type) != mavlink.MAV_MISSION_ACCEPTED and count is not None:
                    raise _Restart(f"vehicle answered {mission_result_name(int(msg.type))} "
                                   f"at item {len(items)} of {count}")
                self.stats.stale += 1
                continue
            if kind == "MISSION_COUNT":
                if count is not None:
                    self.stats.stale += 1
                    continue
                # a late copy of a re-sent MISSION_REQUEST_LIST would restart the
                # vehicle's side under our feet: let it arrive first (as for requests)
                hold = retry.last_send + self._hold() - self.conn.now() if retry.resent \
                    else 0.0
                retry.heard(sample=True)
                count = int(msg.count)
                if progress:
                    progress(0, count)
                if count == 0:
                    self._ack(mtype, mavlink.MAV_MISSION_ACCEPTED)
                    self._last_download_type = mtype
                    return []
                if hold > 0:
                    self._wait(hold)
                state["last"] = self._requester(0, mtype)
                state["last"]()
                retry.sent()
                continue
            # MISSION_ITEM_INT / MISSION_ITEM
            if count is None or int(msg.seq) != len(items):
                self.stats.stale += 1
                continue
            # copies of a re-sent request may still be on their way; PX4 aborts a download
            # on a request older than the previous item, so let them arrive first
            hold = retry.last_send + self._hold() - self.conn.now() if retry.resent else 0.0
            retry.heard(sample=True)
            items.append(_item_from_msg(msg, mtype))
            if progress:
                progress(len(items), count)
            if len(items) == count:
                # if this ACK is lost the vehicle stays in its download until its own
                # timeout; the next upload's error path releases it (see upload)
                self._ack(mtype, mavlink.MAV_MISSION_ACCEPTED)
                self._last_download_type = mtype
                return items
            wait = max(pace, hold)
            if wait > 0 and len(items) < count:
                self._wait(wait)
            state["last"] = self._requester(len(items), mtype)
            state["last"]()
            retry.sent()

    def _wait(self, seconds: float) -> None:
        """Hold the next download request back (draining and discarding what comes)."""
        self.stats.holds += 1
        self.stats.hold_s += seconds
        self._next(self.conn.now() + seconds, frozenset())

    def _hold(self) -> float:
        """How long after the last copy of a re-sent request the next request waits: a
        copy the link delayed (reordered) must reach the vehicle first, or PX4 aborts
        the download. Karn's rule keeps such late answers out of the RTT estimate, so
        the RTO alone can be shorter than the delay (MissionTiming.reorder_hold)."""
        return max(self.rtt.base, self.timing.reorder_hold)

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
            retry.heard(sample=True)
            result = int(msg.type)
            if result == mavlink.MAV_MISSION_ACCEPTED:
                return
            raise MissionTransferError(what, result, mission_result_name(result))

    def set_current(self, seq: int) -> None:
        """Make item `seq` current: MAV_CMD_DO_SET_MISSION_CURRENT, falling back to the
        legacy MISSION_SET_CURRENT (docs/protocol.md#sequences); done when the vehicle ACKs the
        command or reports MISSION_CURRENT(seq)."""
        what = f"set current item {seq}"
        confirmation = {"n": 0}
        mav = self.conn.mav

        def send_cmd() -> None:
            mav.command_long_send(self.target_system, self.target_component,
                                  mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, confirmation["n"] % 256,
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
                    retry.heard()
                    return
                continue
            if int(msg.command) != mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
                continue
            retry.heard(sample=True)
            result = int(msg.result)
            if result == mavlink.MAV_RESULT_ACCEPTED:
                return
            if result == mavlink.MAV_RESULT_UNSUPPORTED:
                state["last"] = send_legacy
                send_legacy()
                retry.sent()
                continue
            if result in (mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
                          mavlink.MAV_RESULT_IN_PROGRESS):  # try again later
                continue
            raise MissionTransferError(what, result, _enum_name("MAV_RESULT", result))


class _Restart(Exception):
    """The vehicle gave up on a transfer: start it again (`result`: its error ack, if any)."""

    def __init__(self, reason: str, result: int | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.result = result


def _plan_type(items: Sequence[MissionItem], mission_type: int | None) -> int:
    if mission_type is not None:
        return mission_type
    kinds = {it.mission_type for it in items}
    if len(kinds) > 1:
        raise ValueError(f"items of several mission types {sorted(kinds)}: upload them apart")
    return kinds.pop() if kinds else MISSION_TYPE_MISSION


def _item_from_msg(msg: Any, mtype: int) -> MissionItem:
    """MissionItem from MISSION_ITEM_INT, or from a legacy float MISSION_ITEM (PX4 in float
    mode answers with those, docs/protocol.md#px4-vehicle-side)."""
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
