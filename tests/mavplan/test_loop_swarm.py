"""One agent per companion computer: several `mavplan replan --uav N` processes form one
swarm; a vehicle that never becomes ready does not hold the others back. Real UDP on
127.0.0.1, processes started and stopped by the tests."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from mavlink_bridge.connection import open_connection
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.signing import write_key
from mavlink_bridge.udp import udp_port_free
from mavplan.demo import flights_from_report
from mission_planner.metrics import evaluate
from mission_planner.scenario import load_scenario
from tests.mavplan.loop_helpers import Loop, wait_daemon

pytestmark = pytest.mark.slow


def test_three_processes_signed_lockstep_equal_simulate(loop: Loop, tmp_path: Path) -> None:
    key = tmp_path / "k.key"
    write_key(key)
    loop.start_sitl("--lockstep", "--key", str(key))
    swarm = {uid: f"127.0.0.1:{loop.swarm + uid - 1}" for uid in (1, 2, 3)}
    daemons = []
    for uid in (1, 2, 3):
        peers = [a for other in (1, 2, 3) if other != uid
                 for a in ("--peer", f"{other}={swarm[other]}")]
        daemons.append(loop.start_daemon(
            "--uav", str(uid), "--swarm-bind", swarm[uid], *peers, "--key", str(key),
            "--lockstep", "--exit-when-done", "--w", "0.5",
            report=f"r{uid}.json", log_name=f"replan{uid}.log"))
    for d in daemons:
        wait_daemon(d, 150, loop)
        assert d.returncode == 0, loop.logs()
    uavs = [u for uid in (1, 2, 3) for u in loop.report(f"r{uid}.json")["uavs"]]
    assert [u["id"] for u in uavs] == [1, 2, 3]
    assert all(u["done"] and not u["lost"] for u in uavs), loop.logs()
    assert sum(u["uploads"] for u in uavs) > len(uavs)     # replaced in flight
    assert len({json.dumps(sorted(u["belief"])) for u in uavs}) == 1
    from mission_planner.scenario import PlannerConfig
    from mission_planner.simulate import RunConfig, simulate

    sc = load_scenario("small")
    flown = evaluate(sc, flights_from_report({"uavs": uavs}), use_model_times=True)
    assert [u.to_json() for u in flown] == [u.to_json() for u in simulate(
        sc, RunConfig(PlannerConfig(w=0.5))).uavs]


class _NeverReady:
    """A vehicle that answers nothing and whose pre-arm checks never pass."""

    def __init__(self, port: int, sysid: int) -> None:
        self.conn = open_connection(f"udpout:127.0.0.1:{port}", system_id=sysid,
                                    component_id=mavlink.MAV_COMP_ID_AUTOPILOT1)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
        while not self.stop.wait(0.2):
            mav = self.conn.mav
            mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                               mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                               mavlink.MAV_STATE_STANDBY)
            mav.sys_status_send(prearm, prearm, 0, 0, 12000, -1, -1, 0, 0, 0, 0, 0, 0)
            mav.gps_raw_int_send(0, mavlink.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, 0, 0, 0, 0, 0)

    def __enter__(self) -> _NeverReady:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.conn.close()


def test_vehicle_never_ready_is_named_and_the_others_fly(loop: Loop) -> None:
    port = next(p for p in range(loop.base - 30, loop.base - 10) if udp_port_free(p))
    loop.start_sitl("--speedup", "20")
    with _NeverReady(port, sysid=7):
        d = loop.start_daemon("--exit-when-done", "--w", "0.5", "--ready-timeout", "4",
                              "--vehicle", f"2=udpin:127.0.0.1:{port}")
        wait_daemon(d, 120, loop)
    assert d.returncode == 1, loop.logs()
    log = (loop.tmp / "replan.log").read_text()
    errors = [line for line in log.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "uav 2" in errors[0] and "not ready to arm" in errors[0], log
    by = {u["id"]: u for u in loop.report()["uavs"]}
    assert by[2]["error"] and not by[2]["done"] and by[2]["uploads"] == 0
    assert by[2]["sysid"] == 7 and by[2]["autopilot"] == "ardupilot"   # learned, auto
    assert by[1]["done"] and by[3]["done"], loop.logs()
