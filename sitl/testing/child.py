"""The simulator side of a test fleet: a process that runs one `sitl.fleet.Fleet`.

The plugin starts this process through a multiprocessing forkserver that has already
imported this module (so a fleet is up in milliseconds, and every fleet has its own PID
that teardown stops). The process answers the test over a control pipe, not over MAVLink:
`fleet.mission()` and `fleet.state()` read the simulator's memory, so they show what a
vehicle really holds whatever the (lossy) link did. Requests are answered in the loop
thread, between two simulation steps (a consistent snapshot of the fleet). When the pipe
closes (the test process died) the fleet stops and the process exits.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from dataclasses import asdict
from multiprocessing.connection import Connection
from typing import Any

from mission_planner.mission_items import MISSION_TYPE_MISSION as MISSION
from mission_planner.scenario import Scenario
from sitl.ardupilot import MODE_NAMES as APM_MODES
from sitl.fleet import Fleet, FleetOptions
from sitl.navigator import (
    MAIN_ALTCTL,
    MAIN_AUTO,
    MAIN_MANUAL,
    MAIN_POSCTL,
    SUB_LAND,
    SUB_LOITER,
    SUB_MISSION,
    SUB_READY,
    SUB_RTL,
    SUB_TAKEOFF,
)
from sitl.vehicle import Vehicle

log = logging.getLogger(__name__)

# The test binds its port only once the fleet is up, so the vehicles' first HEARTBEAT
# finds nobody: for the first HELLO_S wall seconds, every vehicle nobody has spoken to
# also sends one every HELLO_EVERY_S, and a test hears its vehicle at once.
HELLO_S = 2.0
HELLO_EVERY_S = 0.05

__all__ = ["serve"]

_PX4_MAIN = {MAIN_MANUAL: "MANUAL", MAIN_ALTCTL: "ALTCTL", MAIN_POSCTL: "POSCTL"}
_PX4_AUTO = {SUB_READY: "AUTO.READY", SUB_TAKEOFF: "AUTO.TAKEOFF", SUB_LOITER: "AUTO.LOITER",
             SUB_MISSION: "AUTO.MISSION", SUB_RTL: "AUTO.RTL", SUB_LAND: "AUTO.LAND"}


def mode_name(v: Vehicle) -> str:
    """The flight mode as the autopilot's ground stations name it."""
    if v.ap.name == "ardupilot":
        cm = v.ap.heartbeat_values()[0]  # HEARTBEAT field order: custom_mode first
        return APM_MODES.get(cm, f"MODE{cm}")
    nav = v.nav
    if nav.main == MAIN_AUTO:
        return _PX4_AUTO.get(nav.sub, f"AUTO.{nav.sub}")
    return _PX4_MAIN.get(nav.main, f"MAIN{nav.main}")


def vehicle_state(fleet: Fleet, i: int, killed: set[int]) -> dict[str, Any]:
    v = fleet.vehicles[i]
    nav = v.nav
    lat, lon = v.latlon()
    return {"index": i, "uav_id": v.uav.id, "sysid": v.sysid, "autopilot": v.ap.name,
            "running": i not in killed, "alive": v.alive or i in killed,
            "armed": bool(nav.armed), "mode": mode_name(v), "lat": lat, "lon": lon,
            "alt_m": float(nav.st.alt), "on_ground": bool(nav.st.on_ground),
            "current": int(nav.current), "total": len(nav.items),
            "arrived": bool(nav.goal_reached), "complete": bool(nav.complete),
            "t": fleet.t}


def _link(fleet: Fleet, i: int) -> dict[str, Any] | None:
    links = fleet._links
    if links is None:
        return None
    down, up = links[i]  # (vehicle -> test, test -> vehicle), see Fleet._flush/_recv_all
    return {"to_vehicle": asdict(up.stats), "from_vehicle": asdict(down.stats)}


def _in_loop(fleet: Fleet, fn: Any) -> Any:
    """Run fn() in the fleet's loop thread and return its result."""
    done = threading.Event()
    box: list[Any] = []

    def call() -> None:
        try:
            box.append((True, fn()))
        except Exception as exc:  # reported to the test, not lost in the child's log
            box.append((False, f"{type(exc).__name__}: {exc}"))
        done.set()

    fleet.call_soon(call)
    if not done.wait(10.0):
        return False, "the simulation loop did not answer within 10 s"
    ok, val = box[0]
    return ok, val


def _mission(fleet: Fleet, i: int, mtype: int) -> list[Any]:
    v = fleet.vehicles[i]
    plan = v.server.plans.get(mtype)
    items = [] if plan is None else list(plan.items)
    home = getattr(v.server, "_home", None)  # ArduPilot: seq 0 is always home
    if v.ap.name == "ardupilot" and mtype == MISSION and callable(home):
        items = [home(), *items[1:]]
    return items


def _kill(fleet: Fleet, i: int, killed: set[int]) -> None:
    v = fleet.vehicles[i]
    v.take_datagrams()
    v.alive = False  # no physics, no output, deaf: a vehicle switched off
    killed.add(i)


def _restart(fleet: Fleet, i: int, killed: set[int]) -> None:
    fleet.reboot(i)
    killed.discard(i)


def _handle(fleet: Fleet, op: str, arg: Any, killed: set[int]) -> tuple[bool, Any]:
    """One request, answered in the loop thread (a consistent snapshot; pyproj objects
    are used by the thread that made them)."""
    calls: dict[str, Any] = {
        "mission": lambda: _mission(fleet, arg[0], arg[1]),
        "state": lambda: vehicle_state(fleet, arg, killed),
        "states": lambda: [vehicle_state(fleet, i, killed) for i in range(fleet.n)],
        "link": lambda: _link(fleet, arg),
        "time": lambda: fleet.t,
        "kill": lambda: _kill(fleet, arg, killed),
        "restart": lambda: _restart(fleet, arg, killed),
    }
    if op not in calls:
        return False, f"unknown request {op!r}"
    ok, val = _in_loop(fleet, calls[op])
    return bool(ok), val


def _hello(fleet: Fleet) -> None:
    """A HEARTBEAT from every vehicle that no client has spoken to yet."""
    for i, v in enumerate(fleet.vehicles):
        if not fleet._latched[i]:
            v.streams.heartbeat_now()


def _control(fleet: Fleet, conn: Connection, killed: set[int]) -> None:
    """The control pipe's thread: answer the test until it says stop or goes away."""
    hello_until = time.monotonic() + HELLO_S
    try:
        while True:
            if time.monotonic() < hello_until and not conn.poll(HELLO_EVERY_S):
                fleet.call_soon(lambda: _hello(fleet))
                continue
            op, arg = conn.recv()
            if op == "stop":
                break
            try:
                conn.send(_handle(fleet, op, arg, killed))
            except Exception as exc:
                conn.send((False, f"{type(exc).__name__}: {exc}"))
    except (EOFError, OSError):
        pass  # the test went away
    finally:
        fleet.request_stop()


def serve(scenario: Scenario, options: FleetOptions, conn: Connection) -> None:
    """Process entry point: build the fleet, report its ports, run it in this thread while
    another answers the control pipe; return (the process exits) when told to stop."""
    try:
        fleet = Fleet(scenario, options)
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        conn.close()
        return
    conn.send(("ready", {"local_ports": fleet.local_ports}))
    killed: set[int] = set()
    control = threading.Thread(target=_control, args=(fleet, conn, killed),
                               name="sitl-control", daemon=True)
    control.start()
    try:
        fleet.run()
    finally:
        fleet.close()
        with contextlib.suppress(OSError, ValueError):
            conn.send(("stopped", None))
        conn.close()
