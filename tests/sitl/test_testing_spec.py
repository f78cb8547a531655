"""Bad arguments to the fixture factories: one clear error naming the argument."""

from __future__ import annotations

import pytest

from sitl.testing.launch import start_fleet, start_vehicle
from sitl.testing.spec import FixtureArgumentError, vehicle_scenario


@pytest.mark.parametrize(("kw", "words"), [
    ({"scenario": "no-such-scenario"}, ["mavplan_fleet: scenario:", "no-such-scenario"]),
    ({"scenario": 42}, ["scenario", "42"]),
    ({"autopilot": "betaflight"}, ["autopilot", "betaflight", "px4"]),
    ({"autopilot": ["px4", "px4"]}, ["autopilot", "2 entries for 3 vehicles"]),
    ({"speedup": 0}, ["speedup", "> 0"]),
    ({"speedup": "fast"}, ["speedup", "'fast'"]),
    ({"link": {"loss": 1.5}}, ["link['loss']", "1.5", "probability"]),
    ({"link": {"lossy": 0.1}}, ["link['lossy']", "unknown setting", "loss"]),
    ({"link": {"latency_ms": -3}}, ["link['latency_ms']", ">= 0"]),
    ({"link": {"range_m": 100.0}}, ["link['range_m']"]),
    ({"link": [0.2]}, ["link", "dict"]),
    ({"lockstep": "yes"}, ["lockstep", "'yes'"]),
    ({"sensor": 1}, ["sensor", "True or False"]),
    ({"seed": -1}, ["seed", "-1"]),
    ({"model": "rocket"}, ["model", "rocket", "ideal"]),
    ({"telemetry_cap_hz": 0}, ["telemetry_cap_hz", "> 0"]),
])
def test_bad_fleet_argument_names_it(kw: dict[str, object], words: list[str]) -> None:
    with pytest.raises(FixtureArgumentError) as exc:
        start_fleet(**{"scenario": "small", **kw})
    msg = str(exc.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


@pytest.mark.parametrize(("kw", "words"), [
    ({"home": (95.0, 8.0)}, ["mavplan_vehicle: home", "95.0"]),
    ({"home": "zurich"}, ["home", "(latitude, longitude)"]),
    ({"altitude": 0.0}, ["altitude", ">= 1"]),
    ({"speed": -2}, ["speed", "> 0"]),
])
def test_bad_vehicle_argument_names_it(kw: dict[str, object], words: list[str]) -> None:
    with pytest.raises(FixtureArgumentError) as exc:
        start_vehicle(**kw)  # type: ignore[arg-type]
    for w in words:
        assert w in str(exc.value)


def test_unknown_keyword_is_a_type_error_naming_it() -> None:
    with pytest.raises(TypeError, match="speedupp"):
        start_fleet("small", speedupp=3.0)  # type: ignore[call-arg]


def test_vehicle_scenario_starts_at_home_with_its_altitude_and_speed() -> None:
    from mission_planner.geodesy import georef_for

    sc = vehicle_scenario("mavplan_vehicle", (-33.86, 151.21), 35.0, 7.5)
    lat, lon = georef_for(sc.grid).cell_center(sc.fleet.uavs[0].start)
    assert (lat, lon) == pytest.approx((-33.86, 151.21), abs=1e-7)
    assert (sc.fleet.altitude_m, sc.fleet.uavs[0].speed_mps) == (35.0, 7.5)
    assert sc.threat.n_hostile == 0
