"""`mavplan upload` / `download` / `link` against a fake vehicle over loopback UDP."""

from __future__ import annotations

import dataclasses
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from mavlink_bridge.connection import open_connection
from mavlink_bridge.signing import SigningConfig, write_key
from mavlink_bridge.testing import FakeVehicle, VehicleThread
from mavplan.cli import main
from mission_planner.mission_items import MissionItem
from mission_planner.plan_file import make_plan, read_plan, write_plan
from mission_planner.wpl_file import read_wpl
from tests.conftest import free_udp_port
from tests.mavlink_bridge.helpers import make_mission

pytestmark = pytest.mark.slow

HOME = (47.397742, 8.545594, 488.0)


class Vehicle:
    """A FakeVehicle bound to its own port, sending to the GCS port (PX4 style)."""

    def __init__(self, key: bytes | None = None, cls: type[FakeVehicle] = FakeVehicle,
                 **kw) -> None:
        self.gcs_port, self.port = free_udp_port(), free_udp_port()
        signing = SigningConfig(key) if key else None
        self.conn = open_connection(f"udpin:127.0.0.1:{self.port}", 1, 1, signing,
                                    clients=[("127.0.0.1", self.gcs_port)])
        self.vehicle = cls(self.conn, heartbeat_period=0.1, **kw)
        self.thread = VehicleThread(self.vehicle)

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.gcs_port}"

    def __enter__(self) -> Vehicle:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.thread.stop()
        self.conn.close()


def fence_items() -> list[MissionItem]:
    return [MissionItem(i, 0, 5001, int(i == 0), 0, 4.0, 0, 0, 0, 473970000 + 3000 * (i % 2),
                        85450000 + 3000 * (i // 2), 0.0, 1) for i in range(4)]


@pytest.fixture
def plan_file(tmp_path: Path) -> Path:
    p = tmp_path / "m.plan"
    write_plan(p, make_plan(make_mission(12), HOME, "px4", fence=fence_items()))
    return p


def test_upload_plan_with_verify(plan_file: Path, capsys) -> None:
    with Vehicle() as v:
        rc = main(["upload", str(plan_file), "--connect", v.url, "--verify", "--timeout", "3"])
        out, err = capsys.readouterr()
        assert rc == 0, err
        assert "uploaded 12 mission item(s)" in out and "verified 4 fence item(s)" in out
        assert "12/12" in err  # progress bar
        data = read_plan(plan_file)
        assert v.vehicle.plans[0] == [it for it in data.mission]
        assert len(v.vehicle.plans[1]) == 4


def test_upload_type_then_download_plan_and_waypoints(plan_file: Path, tmp_path: Path,
                                                      capsys) -> None:
    with Vehicle() as v:
        assert main(["upload", str(plan_file), "--connect", v.url, "--type", "mission"]) == 0
        assert v.vehicle.plans[1] == []
        out_plan, out_wpl = tmp_path / "got.plan", tmp_path / "got.waypoints"
        assert main(["download", "--connect", v.url, "-o", str(out_plan)]) == 0
        assert main(["download", "--connect", v.url, "-o", str(out_wpl)]) == 0
    sent = read_plan(plan_file).mission
    assert [(i.command, i.x, i.y) for i in read_plan(out_plan).mission] == [
        (i.command, i.x, i.y) for i in sent]
    assert [(i.command, i.x, i.y) for i in read_wpl(out_wpl).items] == [
        (i.command, i.x, i.y) for i in sent]


def test_vehicle_refusal_is_one_line_exit_2(plan_file: Path, capsys) -> None:
    with Vehicle(capacity=3) as v:
        rc = main(["upload", str(plan_file), "--connect", v.url, "--type", "mission"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.strip().splitlines()[-1].endswith("MAV_MISSION_NO_SPACE")
    assert "mavplan: error: vehicle refused the mission upload" in err


def test_no_vehicle_is_one_line_exit_2(plan_file: Path, capsys) -> None:
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    rc = main(["upload", str(plan_file), "--connect", url, "--timeout", "0.5"])
    err = capsys.readouterr().err
    assert rc == 2 and err == f"mavplan: error: --connect {url}: no vehicle heard within 0.5 s\n"


def test_bad_url_is_one_line_exit_2(plan_file: Path, capsys) -> None:
    assert main(["upload", str(plan_file), "--connect", "udp:nowhere"]) == 2
    assert "--connect 'udp:nowhere'" in capsys.readouterr().err


def test_bad_key_file_exit_2(plan_file: Path, tmp_path: Path, capsys) -> None:
    key = tmp_path / "k.key"
    key.write_text("not a key")
    assert main(["upload", str(plan_file), "--connect", "udpin:127.0.0.1:1", "--key",
                 str(key)]) == 2
    assert "k.key" in capsys.readouterr().err


def test_signed_upload(plan_file: Path, tmp_path: Path, capsys) -> None:
    key = write_key(tmp_path / "team.key")
    with Vehicle(key=key) as v:
        assert main(["upload", str(plan_file), "--connect", v.url, "--key",
                     str(tmp_path / "team.key"), "--type", "mission"]) == 0
        assert len(v.vehicle.plans[0]) == 12
        assert v.conn.guard.stats.accepted_signed > 0 and v.conn.stats.unsigned == 0
        # the same vehicle ignores an unsigned GCS
        rc = main(["upload", str(plan_file), "--connect", v.url, "--timeout", "0.5"])
    assert rc == 2 and "give its key with --key" in capsys.readouterr().err


def test_link_command_proxies_an_upload(plan_file: Path, capsys) -> None:
    with Vehicle() as v:
        # vehicle -> proxy(listen = GCS port) -> our GCS on another port
        gcs_port = free_udp_port()
        proc = subprocess.Popen(
            [sys.executable, "-m", "mavplan", "link", "--listen", f"127.0.0.1:{v.gcs_port}",
             "--to", f"127.0.0.1:{gcs_port}", "--link-loss", "0.2", "--link-dup", "0.1",
             "--seed", "3", "--duration", "30"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert proc.stdout is not None
            assert "link 127.0.0.1" in proc.stdout.readline()
            rc = main(["upload", str(plan_file), "--connect", f"udpin:127.0.0.1:{gcs_port}",
                       "--type", "mission", "--verify"])
            assert rc == 0, capsys.readouterr().err
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    assert len(v.vehicle.plans[0]) == 12


def test_link_command_bad_address(capsys) -> None:
    assert main(["link", "--listen", "nowhere", "--to", "127.0.0.1:1"]) == 2
    assert "--listen 'nowhere'" in capsys.readouterr().err


def _free_block(n: int = 12) -> int:
    """A base port P with P..P+n and P-40..P-40+n free on 127.0.0.1."""
    import random

    rng = random.Random()
    for _ in range(50):
        base = rng.randrange(20000, 60000)
        socks = []
        try:
            for p in [*range(base, base + n), *range(base - 40, base - 40 + n)]:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", p))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free port block")


def test_upload_verify_download_against_the_sitl_vehicle(plan_file: Path, tmp_path: Path,
                                                         capsys) -> None:
    pytest.importorskip("sitl.cli")
    base = _free_block()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mavplan", "sitl", "paper", "--base-port", str(base),
         "--duration", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert "vehicle 1" in proc.stdout.readline()
        url = f"udpin:127.0.0.1:{base - 40}"
        rc = main(["upload", str(plan_file), "--connect", url, "--verify", "--timeout", "10"])
        assert rc == 0, capsys.readouterr().err
        out = tmp_path / "back.plan"
        assert main(["download", "--connect", url, "-o", str(out)]) == 0
        sent, got = read_plan(plan_file), read_plan(out)
        assert _fields(got.mission) == _fields(sent.mission)
        assert _fields(got.fence) == _fields(sent.fence) and len(got.fence) == 4
        # home is what the vehicle's HOME_POSITION says: vehicle 1's start cell centre
        from mission_planner.geodesy import georef_for
        from mission_planner.scenario import load_scenario

        sc = load_scenario("paper")
        lat, lon = georef_for(sc.grid).cell_center(sc.fleet.uavs[0].start)
        assert got.home == pytest.approx((lat, lon, 0.0), abs=1e-7)
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_upload_with_udpout_to_the_vehicle_port(plan_file: Path, capsys) -> None:
    with Vehicle() as v:
        rc = main(["upload", str(plan_file), "--connect", f"udpout:127.0.0.1:{v.port}",
                   "--type", "mission", "--timeout", "3"])
        assert rc == 0, capsys.readouterr().err
        assert len(v.vehicle.plans[0]) == 12


class AlteringVehicle(FakeVehicle):
    """Stores a mission other than the one it was sent: item 3 ends up 5 m higher."""

    def _final_ack(self, sender, mtype, crc) -> None:
        plan = self.plans[mtype]
        if mtype == 0 and len(plan) > 3:
            plan[3] = dataclasses.replace(plan[3], z=plan[3].z + 5.0)
        super()._final_ack(sender, mtype, crc)


def test_verify_fails_on_a_vehicle_that_stores_something_else(plan_file: Path, capsys) -> None:
    with Vehicle(cls=AlteringVehicle) as v:
        rc = main(["upload", str(plan_file), "--connect", v.url, "--verify", "--type",
                   "mission"])
    out, err = capsys.readouterr()
    assert rc == 2
    assert "uploaded 12 mission item(s)" in out and "verified" not in out
    last = err.strip().splitlines()[-1]
    assert last.startswith("mavplan: error: --verify: mission on system 1 differs")
    assert "3" in last and "Traceback" not in err


def test_verify_passes_the_same_upload_on_an_honest_vehicle(plan_file: Path, capsys) -> None:
    with Vehicle() as v:
        rc = main(["upload", str(plan_file), "--connect", v.url, "--verify", "--type",
                   "mission"])
    assert rc == 0, capsys.readouterr().err
    assert "verified 12 mission item(s)" in capsys.readouterr().out


def _fields(items: list[MissionItem]) -> list[tuple]:
    """Every field of every item (NaN made comparable)."""
    return [tuple("nan" if isinstance(v, float) and v != v else v
                  for v in dataclasses.astuple(i)) for i in items]


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_download_writes_the_whole_plan_home_included(flavour: str, plan_file: Path,
                                                      tmp_path: Path, capsys) -> None:
    vehicle_home = (473981234, 85467890, 512.5)  # not the file's home
    with Vehicle(flavour=flavour, home=vehicle_home) as v:
        assert main(["upload", str(plan_file), "--connect", v.url]) == 0, \
            capsys.readouterr().err
        stored = {t: list(v.vehicle.plans[t]) for t in (0, 1)}
        out = tmp_path / "back.plan"
        assert main(["download", "--connect", v.url, "-o", str(out)]) == 0
    sent = read_plan(plan_file, flavour)
    got = read_plan(out)
    assert got.autopilot == flavour
    assert _fields(got.fence) == _fields(stored[1]) == _fields(sent.fence)
    assert got.rally == []
    if flavour == "ardupilot":
        # seq 0 is the vehicle's own home: the file's home is that one, altitude included
        assert got.home == (vehicle_home[0] / 1e7, vehicle_home[1] / 1e7, vehicle_home[2])
        h = got.mission[0]
        assert (h.command, h.x, h.y, h.z) == (16, *vehicle_home)
        assert _fields(got.mission[1:]) == _fields(stored[0][1:]) == _fields(sent.mission[1:])
    else:
        # this vehicle answers no HOME_POSITION: home is the first positional item, at 0 m
        # AMSL, and the items are exactly those sent
        first = next(i for i in sent.mission if i.frame in (0, 3, 5, 6) and (i.x or i.y))
        assert got.home == (first.x / 1e7, first.y / 1e7, 0.0)
        assert _fields(got.mission) == _fields(stored[0]) == _fields(sent.mission)
