"""What a test holds: a running SITL fleet in its own process, and how to query it.

`SitlFleet` talks to its process over the control pipe (sitl/testing/child.py); the
vehicles themselves speak MAVLink over UDP to the ports `url()` names. `close()` stops the
process by PID (SIGTERM, then SIGKILL) and frees its ports; the fixtures call it at
teardown whatever the test's outcome.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import TYPE_CHECKING, Any

from mavlink_bridge.link import LinkStats
from mission_planner.mission_items import MissionItem
from mission_planner.scenario import Scenario
from sitl.testing.ports import PortReservation

if TYPE_CHECKING:
    from sitl.fleet import FleetOptions

__all__ = ["LinkReport", "SitlFleet", "VehicleState", "URL_STYLES"]

URL_STYLES = ("pymavlink", "mavsdk")
HOST = "127.0.0.1"


@dataclass(frozen=True)
class VehicleState:
    """One vehicle as the simulator sees it (not as its telemetry reports it)."""

    uav_id: int
    sysid: int
    autopilot: str
    running: bool  # False after fleet.kill() until fleet.restart()
    alive: bool  # False once shot down (lethal fleets)
    armed: bool
    mode: str  # PX4 "AUTO.MISSION", ArduCopter "AUTO", ...
    lat: float
    lon: float
    alt_m: float  # above home
    on_ground: bool
    current: int  # the mission item being flown
    total: int  # items in the mission being flown
    arrived: bool  # the mission's last waypoint reached
    complete: bool  # every item done
    t: float  # simulated seconds since the fleet started

    def describe(self) -> str:
        """One line: what the vehicle is doing."""
        if not self.running:
            return f"uav {self.uav_id}: switched off (fleet.kill)"
        if not self.alive:
            return f"uav {self.uav_id}: shot down"
        where = f"at {self.lat:.6f},{self.lon:.6f} alt {self.alt_m:.1f} m"
        prog = "no mission" if not self.total else f"item {self.current}/{self.total}"
        done = "arrived" if self.arrived else ("complete" if self.complete else "not arrived")
        return (f"uav {self.uav_id} ({self.autopilot}): {'armed' if self.armed else 'disarmed'}"
                f", {self.mode}, {prog}, {where}"
                f"{' on the ground' if self.on_ground else ''}, {done}")


@dataclass(frozen=True)
class LinkReport:
    """What the fake link between the test and one vehicle did, each way."""

    to_vehicle: LinkStats = field(default_factory=LinkStats)
    from_vehicle: LinkStats = field(default_factory=LinkStats)
    impaired: bool = False  # False: the fleet has no fake link (all counts 0)

    @property
    def dropped(self) -> int:
        return self.to_vehicle.dropped + self.from_vehicle.dropped

    @property
    def duplicated(self) -> int:
        return self.to_vehicle.duplicated + self.from_vehicle.duplicated

    @property
    def delayed(self) -> int:
        return self.to_vehicle.delayed + self.from_vehicle.delayed


class SitlFleet:
    """A fleet of simulated vehicles running in process `pid`, for one test.

    Vehicles are named by their scenario UAV id (`uav_id`); a one-vehicle fleet also
    accepts `uav_id=None`.
    """

    def __init__(self, scenario: Scenario, options: FleetOptions, process: BaseProcess,
                 conn: Connection, local_ports: list[int], ports: PortReservation) -> None:
        self.scenario = scenario
        self.options = options
        self._proc = process
        self._conn = conn
        self._ports = ports
        self._lock = threading.Lock()
        self._ids = [u.id for u in scenario.fleet.uavs]
        self.local_ports = list(local_ports)  # where each vehicle listens
        self.ports = list(ports.ports)  # where each vehicle sends: the test binds these
        self.pid: int = process.pid or 0
        self.closed = False

    # ------------------------------------------------------------------ naming
    @property
    def uav_ids(self) -> list[int]:
        return list(self._ids)

    def _index(self, uav_id: int | None) -> int:
        if uav_id is None:
            if len(self._ids) != 1:
                raise ValueError(f"uav_id: this fleet has {len(self._ids)} vehicles "
                                 f"({self._ids}); say which")
            return 0
        if uav_id not in self._ids:
            raise ValueError(f"uav_id {uav_id!r}: not in this fleet (UAV ids {self._ids})")
        return self._ids.index(uav_id)

    def sysid(self, uav_id: int | None = None) -> int:
        """The MAVLink system id of a vehicle (its position in the scenario, from 1)."""
        return self._index(uav_id) + 1

    def url(self, uav_id: int | None = None, style: str = "pymavlink") -> str:
        """Where the test's code listens for this vehicle.

        Parameters
        ----------
        uav_id : int, optional
            The vehicle (its scenario UAV id); may be omitted for a one-vehicle fleet.
        style : str
            ``"pymavlink"`` gives ``udpin:127.0.0.1:PORT`` (``mavutil.mavlink_connection``),
            ``"mavsdk"`` gives ``udpin://127.0.0.1:PORT`` (MAVSDK 4 ``add_any_connection``).

        Returns
        -------
        str
            The connection string. The vehicle sends to that port and answers whoever
            talks to it from there.

        Raises
        ------
        ValueError
            Unknown vehicle or style.
        """
        port = self.ports[self._index(uav_id)]
        if style == "pymavlink":
            return f"udpin:{HOST}:{port}"
        if style == "mavsdk":
            return f"udpin://{HOST}:{port}"
        raise ValueError(f"style {style!r}: choose from {', '.join(URL_STYLES)}")

    # ------------------------------------------------------------------ queries
    def _ask(self, op: str, arg: Any = None) -> Any:
        if self.closed:
            raise RuntimeError("this fleet has been stopped")
        with self._lock:
            try:
                self._conn.send((op, arg))
                if not self._conn.poll(15.0):
                    raise RuntimeError(f"the SITL process {self.pid} did not answer {op!r}")
                ok, val = self._conn.recv()
            except (EOFError, OSError, BrokenPipeError):
                raise RuntimeError(f"the SITL process {self.pid} is gone "
                                   f"(exit code {self._proc.exitcode})") from None
        if ok is not True:
            raise RuntimeError(f"SITL process {self.pid}: {op}: {val}")
        return val

    def mission(self, uav_id: int | None = None, mission_type: int = 0) -> list[MissionItem]:
        """The items the vehicle holds, read from the simulator (not over MAVLink).

        `mission_type` is MAV_MISSION_TYPE (0 mission, 1 fence, 2 rally). An ArduPilot
        vehicle holds its stored form (home at seq 0, see docs/sitl.md)."""
        items: list[MissionItem] = self._ask("mission", (self._index(uav_id), mission_type))
        return items

    def state(self, uav_id: int | None = None) -> VehicleState:
        """Armed, mode, position, current item, arrived: the simulator's truth."""
        return VehicleState(**{k: v for k, v in self._ask("state", self._index(uav_id)).items()
                               if k != "index"})

    def states(self) -> list[VehicleState]:
        return [VehicleState(**{k: v for k, v in d.items() if k != "index"})
                for d in self._ask("states")]

    def sim_time(self) -> float:
        """Simulated seconds since the fleet started."""
        t: float = self._ask("time")
        return t

    def link_stats(self, uav_id: int | None = None) -> LinkReport:
        """What the fake link dropped, duplicated and delayed, each way."""
        d = self._ask("link", self._index(uav_id))
        if d is None:
            return LinkReport()
        return LinkReport(LinkStats(**d["to_vehicle"]), LinkStats(**d["from_vehicle"]), True)

    def wait_until(self, predicate: Callable[[SitlFleet], bool], timeout_s: float = 30.0,
                   wall_timeout_s: float | None = None, poll_s: float = 0.02) -> None:
        """Wait until `predicate(fleet)` is true.

        Parameters
        ----------
        predicate : callable
            Called with this fleet, e.g. ``lambda f: f.state(1).arrived``.
        timeout_s : float
            Simulated seconds to wait (the fleet's clock: at speedup 10, 30 s pass in about
            3 s of wall time; in lockstep, only while the agents let time run).
        wall_timeout_s : float, optional
            A wall-clock limit as well, for when simulated time does not advance (default
            5 x the wall time `timeout_s` should take, plus 10 s).
        poll_s : float
            Wall seconds between two evaluations.

        Raises
        ------
        TimeoutError
            Time ran out; the message says what every vehicle was doing.
        """
        speed = 1.0 if self.options.lockstep else self.options.speedup
        wall_limit = (wall_timeout_s if wall_timeout_s is not None
                      else 5.0 * timeout_s / speed + 10.0)
        t0, w0 = self.sim_time(), time.monotonic()
        while True:
            if predicate(self):
                return
            t, w = self.sim_time(), time.monotonic()
            if t - t0 >= timeout_s or w - w0 >= wall_limit:
                raise TimeoutError(
                    f"wait_until: condition still false after {t - t0:.1f} s simulated "
                    f"({w - w0:.1f} s wall, limit {timeout_s:g} s simulated); "
                    + "; ".join(s.describe() for s in self.states()))
            time.sleep(poll_s)  # polling the condition, not waiting a fixed time

    # ------------------------------------------------------------------ faults
    def kill(self, uav_id: int | None = None) -> None:
        """Switch a vehicle off: it stops flying, sending and listening (its port stays
        reserved for restart())."""
        self._ask("kill", self._index(uav_id))

    def restart(self, uav_id: int | None = None) -> None:
        """Boot a vehicle again: disarmed on the ground at its start, stored mission kept."""
        self._ask("restart", self._index(uav_id))

    # ------------------------------------------------------------------ teardown
    def close(self, grace_s: float = 5.0) -> None:
        """Stop the SITL process by PID and release the ports (idempotent)."""
        if self.closed:
            return
        self.closed = True
        try:
            with contextlib.suppress(OSError, ValueError):
                self._conn.send(("stop", None))
            self._proc.join(grace_s)
            if self._proc.exitcode is None and self.pid:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(self.pid, signal.SIGTERM)
                self._proc.join(grace_s)
            if self._proc.exitcode is None and self.pid:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(self.pid, signal.SIGKILL)
                self._proc.join(grace_s)
        finally:
            with contextlib.suppress(OSError):
                self._conn.close()
            self._ports.release()

    def __enter__(self) -> SitlFleet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"SitlFleet({self.scenario.name!r}, pid={self.pid}, "
                f"uavs={self._ids}, ports={self.ports})")
