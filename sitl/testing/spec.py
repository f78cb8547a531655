"""The fixtures' arguments checked and turned into a scenario and fleet options.

Every bad value raises `FixtureArgumentError` (a ValueError) whose one-line message names
the fixture and the argument, e.g. ``mavplan_fleet: link["loss"]: 1.5 is not a
probability in [0, 1]``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mavlink_bridge.link import LinkConfig
from mission_planner.errors import ScenarioError
from mission_planner.geodesy import WGS84
from mission_planner.scenario import Scenario, load_scenario, parse_scenario
from sitl.fleet import FleetOptions
from sitl.flight_models import MODELS
from sitl.personality import AUTOPILOT_NAMES

__all__ = ["FixtureArgumentError", "fleet_options", "link_config", "load", "vehicle_scenario"]

LINK_KEYS = tuple(f.name for f in dataclasses.fields(LinkConfig) if f.name != "range_m")


class FixtureArgumentError(ValueError):
    """A fixture factory was called with a bad argument (the message names it)."""


def _fail(who: str, arg: str, msg: str) -> FixtureArgumentError:
    return FixtureArgumentError(f"{who}: {arg}: {msg}")


def _number(who: str, arg: str, v: Any, lo: float | None = None, lo_open: bool = False,
            hi: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _fail(who, arg, f"{v!r} is not a finite number")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise _fail(who, arg, f"{v!r}: must be {'>' if lo_open else '>='} {lo:g}")
    if hi is not None and v > hi:
        raise _fail(who, arg, f"{v!r}: must be <= {hi:g}")
    return float(v)


def _flag(who: str, arg: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise _fail(who, arg, f"{v!r} is not True or False")
    return v


def load(who: str, scenario: Any) -> Scenario:
    """A bundled scenario name, a path to a scenario file, or a Scenario."""
    if isinstance(scenario, Scenario):
        return scenario
    if not isinstance(scenario, str | Path):
        raise _fail(who, "scenario", f"{scenario!r} is not a scenario name or file")
    try:
        return load_scenario(scenario)
    except ScenarioError as exc:
        raise _fail(who, "scenario", str(exc)) from None


def link_config(who: str, link: Any) -> LinkConfig | None:
    """`link` as a dict of LinkConfig fields (or a LinkConfig); None or {} for no link."""
    if link is None:
        return None
    if isinstance(link, LinkConfig):
        cfg = link
    else:
        if not isinstance(link, Mapping):
            raise _fail(who, "link", f"{link!r} is not a dict such as {{'loss': 0.2}}")
        for k, v in link.items():
            if k not in LINK_KEYS:
                raise _fail(who, f"link[{k!r}]", f"unknown setting (choose from "
                            f"{', '.join(LINK_KEYS)})")
            if v is not None or k != "bandwidth_bps":
                _number(who, f"link[{k!r}]", v)
        try:
            cfg = LinkConfig(**dict(link))
        except ValueError as exc:  # "link loss 1.5 is not a probability in [0, 1]"
            name = next((k for k in link if f" {k} " in f" {exc} "), None)
            where = f"link[{name!r}]" if name else "link"
            raise _fail(who, where, str(exc).removeprefix("link ")) from None
    if cfg.range_m is not None:
        raise _fail(who, "link['range_m']", "a range limit applies between vehicles, not "
                    "between the test and a vehicle")
    return None if cfg.perfect else cfg


def _autopilots(who: str, autopilot: Any, n: int) -> tuple[str, ...]:
    names = (autopilot,) if isinstance(autopilot, str) else autopilot
    if not isinstance(names, Sequence) or not names:
        raise _fail(who, "autopilot", f"{autopilot!r}: give a name or a list of names")
    for a in names:
        if a not in AUTOPILOT_NAMES:
            raise _fail(who, "autopilot", f"{a!r} is not an autopilot (choose from "
                        f"{', '.join(AUTOPILOT_NAMES)})")
    if len(names) not in (1, n):
        raise _fail(who, "autopilot", f"{len(names)} entries for {n} vehicles (give one for "
                    "all, or one per vehicle)")
    return tuple(names)


def fleet_options(who: str, scenario: Scenario, *, autopilot: Any, speedup: Any,
                  link: Any, lockstep: Any, sensor: Any, seed: Any, model: Any,
                  telemetry_cap_hz: Any, lethal: Any, remote_ports: list[int]) -> FleetOptions:
    """FleetOptions for a fleet whose vehicle i sends to 127.0.0.1:remote_ports[i]."""
    n = len(scenario.fleet.uavs)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _fail(who, "seed", f"{seed!r} is not an integer >= 0")
    if model not in MODELS:
        raise _fail(who, "model", f"{model!r} is not a flight model (choose from "
                    f"{', '.join(MODELS)})")
    cap = None if telemetry_cap_hz is None else _number(who, "telemetry_cap_hz",
                                                        telemetry_cap_hz, 0.0, True)
    return FleetOptions(model=model, speedup=_number(who, "speedup", speedup, 0.0, True, 1e4),
                        seed=seed, local_ports=(0,) * n, remote_ports=tuple(remote_ports),
                        lethal=_flag(who, "lethal", lethal), telemetry_cap_hz=cap,
                        link=link_config(who, link), lockstep=_flag(who, "lockstep", lockstep),
                        sensor=_flag(who, "sensor", sensor),
                        autopilot=_autopilots(who, autopilot, n))


def vehicle_scenario(who: str, home: Any, altitude: Any, speed: Any) -> Scenario:
    """A one-UAV scenario whose vehicle starts at `home` (lat, lon degrees), with cruise
    `altitude` (m above home) and `speed` (m/s), on a 1 km square of 25 m cells around it
    with no hostile agents."""
    if (not isinstance(home, Sequence) or isinstance(home, str) or len(home) != 2):
        raise _fail(who, "home", f"{home!r} is not a (latitude, longitude) pair")
    lat = _number(who, "home", home[0], -89.0, hi=89.0)
    lon = _number(who, "home", home[1], -180.0, hi=180.0)
    alt = _number(who, "altitude", altitude, 1.0, hi=10000.0)
    spd = _number(who, "speed", speed, 0.0, True, 300.0)
    n, cell, start = 41, 25.0, (20, 20)
    # the start cell's centre must be `home`; the grid's projection is azimuthal
    # equidistant about its corner, so the centre is a geodesic (distance, azimuth) away
    # from the corner: find the corner with pyproj.Geod (no CRS database, unlike a
    # Transformer), correcting the first guess twice
    e = n_ = (start[0] + 0.5) * cell
    az, dist = math.degrees(math.atan2(e, n_)), math.hypot(e, n_)
    olon, olat, _ = WGS84.fwd(lon, lat, az + 180.0, dist)
    for _ in range(3):
        clon, clat, _ = WGS84.fwd(olon, olat, az, dist)
        olat, olon = olat + (lat - clat), olon + (lon - clon)
    doc = {"name": "vehicle", "grid": {"nx": n, "ny": n, "cell_size_m": cell,
                                       "origin_lat": olat, "origin_lon": olon},
           "threat": {"n_hostile": 0},
           "fleet": {"altitude_m": alt, "speed_mps": spd,
                     "uav": [{"id": 1, "start": list(start), "goal": [n - 1, start[1]]}]}}
    try:
        return parse_scenario(doc, f"{who}(home={home!r})")
    except ScenarioError as exc:
        raise _fail(who, "home", str(exc)) from None
