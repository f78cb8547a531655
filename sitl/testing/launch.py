"""Start a test fleet's process: a multiprocessing forkserver child.

Why a forkserver: a fresh interpreter needs about a second (numpy, pyproj and the MAVLink
dialect) before its first HEARTBEAT; the forkserver pays that once per test session (per
pytest-xdist worker) with sitl/testing/child.py preloaded, and each fleet is then a fork
of it, ready in milliseconds, with its own PID. The forkserver is single-threaded, so
forking it is safe even when the test process runs threads (MAVSDK, pytest-timeout).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.forkserver
from collections.abc import Iterator
from multiprocessing import popen_forkserver, spawn
from multiprocessing.context import BaseContext, ForkServerProcess
from typing import Any

from mission_planner.scenario import Scenario
from sitl.testing import spec
from sitl.testing.handle import SitlFleet
from sitl.testing.ports import reserve_ports

__all__ = ["start_fleet", "start_vehicle", "warm_up"]

PRELOAD = ["sitl.testing.preload"]
DEFAULT_HOME = (47.397742, 8.545594)
_READY_TIMEOUT_S = 60.0


@contextlib.contextmanager
def _without_main() -> Iterator[None]:
    """multiprocessing re-runs the parent's main script in each child (for pickled
    functions defined there); ours come from sitl.testing, and re-running pytest's or a
    user's script costs time and may have side effects, so the child skips it."""
    orig = spawn.get_preparation_data

    def prep(name: str) -> dict[str, Any]:
        d: dict[str, Any] = orig(name)
        d.pop("init_main_from_path", None)
        d.pop("init_main_from_name", None)
        return d

    spawn.get_preparation_data = prep
    try:
        yield
    finally:
        spawn.get_preparation_data = orig


class _Popen(popen_forkserver.Popen):
    def _launch(self, process_obj: Any) -> None:
        with _without_main():
            super()._launch(process_obj)  # type: ignore[misc]


class _Process(ForkServerProcess):
    @staticmethod
    def _Popen(process_obj: Any) -> Any:
        return _Popen(process_obj)


def _context() -> BaseContext:
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


def warm_up() -> None:
    """Start the forkserver now (it imports the simulator in the background)."""
    _context()
    multiprocessing.forkserver.ensure_running()


def start_fleet(scenario: Any = "small", *, autopilot: Any = "px4", speedup: Any = 10.0,
                link: Any = None, lockstep: Any = False, sensor: Any = True, seed: Any = 0,
                model: Any = "ideal", telemetry_cap_hz: Any = None, lethal: Any = False,
                who: str = "mavplan_fleet") -> SitlFleet:
    """Start a SITL fleet for `scenario` on free loopback ports.

    Parameters
    ----------
    scenario : str, Path or Scenario
        A bundled scenario name (``"small"``), a scenario file, or a Scenario.
    autopilot : str or list of str
        ``"px4"`` or ``"ardupilot"`` for all vehicles, or one per vehicle.
    speedup : float
        Simulated seconds per wall second.
    link : dict, optional
        Fake link settings between the test and every vehicle, both ways: ``loss``,
        ``dup``, ``reorder`` (probabilities), ``latency_ms``, ``jitter_ms``,
        ``reorder_delay_ms``, ``bandwidth_bps``, ``queue_ms``, ``seed``.
    lockstep : bool
        Hold simulated time at each event until every vehicle's agent acknowledges it.
    sensor : bool
        Vehicles send their sensor reports.
    seed, model, telemetry_cap_hz, lethal
        As `mavplan sitl`'s --seed, --model, --telemetry-cap and --lethal.
    who : str
        The name errors start with.

    Returns
    -------
    SitlFleet
        Running; call ``close()`` (the fixtures do) to stop its process.

    Raises
    ------
    FixtureArgumentError
        A bad argument (the message names it).
    RuntimeError
        The SITL process could not start.
    """
    sc: Scenario = spec.load(who, scenario)
    ports = reserve_ports(len(sc.fleet.uavs))
    try:
        opts = spec.fleet_options(who, sc, autopilot=autopilot, speedup=speedup, link=link,
                                  lockstep=lockstep, sensor=sensor, seed=seed, model=model,
                                  telemetry_cap_hz=telemetry_cap_hz, lethal=lethal,
                                  remote_ports=ports.ports)
        ctx = _context()
        parent, child = ctx.Pipe()
        proc = _Process(target=_serve, args=(sc, opts, child), daemon=True,
                        name=f"mavplan-sitl-{sc.name}")
        proc.start()
        child.close()
    except BaseException:
        ports.release()
        raise
    fleet = SitlFleet(sc, opts, proc, parent, [], ports)
    try:
        if not parent.poll(_READY_TIMEOUT_S):
            raise RuntimeError(f"{who}: the SITL process did not start within "
                               f"{_READY_TIMEOUT_S:g} s")
        kind, info = parent.recv()
        if kind != "ready":
            raise RuntimeError(f"{who}: the SITL process failed: {info}")
    except BaseException:
        fleet.close()
        raise
    fleet.local_ports = list(info["local_ports"])
    return fleet


def start_vehicle(home: Any = DEFAULT_HOME, altitude: Any = 20.0,
                  speed: Any = 5.0, *, who: str = "mavplan_vehicle",
                  **kw: Any) -> SitlFleet:
    """One vehicle at `home` (lat, lon), cruising at `altitude` m and `speed` m/s; the
    other arguments are start_fleet's."""
    sc = spec.vehicle_scenario(who, home, altitude, speed)
    return start_fleet(sc, who=who, **kw)


def _serve(scenario: Scenario, options: Any, conn: Any) -> None:
    from sitl.testing.child import serve

    serve(scenario, options, conn)
