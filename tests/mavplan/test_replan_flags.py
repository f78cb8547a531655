"""Bad values of `mavplan replan`'s vehicle and swarm flags: one line naming the flag, exit 2,
before any socket is opened."""

from __future__ import annotations

from pathlib import Path

import pytest

from mavplan.cli import main

BAD = [
    (["--vehicle", "1"], "--vehicle"),
    (["--vehicle", "x=udpin:127.0.0.1:14540"], "--vehicle"),
    (["--vehicle", "1=bogus:127.0.0.1"], "--vehicle"),
    (["--vehicle", "9=udpin:127.0.0.1:14540"], "--vehicle"),       # no UAV 9 in small
    (["--peer", "2=127.0.0.1"], "--peer"),
    (["--peer", "2=127.0.0.1:99999"], "--peer"),
    (["--peer", "two=127.0.0.1:15541"], "--peer"),
    (["--peer", "9=127.0.0.1:15541"], "--peer"),
    (["--uav", "1", "--peer", "1=127.0.0.1:15541"], "--peer"),     # runs here
    (["--uav", "x"], "--uav"),
    (["--uav", "7"], "--uav"),
    (["--swarm-bind", "127.0.0.1"], "--swarm-bind"),
    (["--swarm-bind", "127.0.0.1:0"], "--swarm-bind"),
    (["--swarm-bind", "no-such-host.invalid:15540"], "--swarm-bind"),
    (["--swarm-bind", "0.0.0.0:15540"], "--key"),                  # off loopback, unsigned
    (["--ready-timeout", "0"], "--ready-timeout"),
    (["--gcs", "tcp:127.0.0.1:5760"], "--gcs"),
    (["--gcs", "udpout:127.0.0.1"], "--gcs"),
    (["--gcs", "udpin:127.0.0.1:14550", "--gcs", "udpin:127.0.0.1:14551"], "--gcs"),
    (["--gcs", "udpout:no-such-host.invalid:14550"], "--gcs"),
]


@pytest.mark.parametrize(("flags", "named"), BAD)
def test_bad_value_is_one_line_exit_2(flags: list[str], named: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replan", "small", *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err, err


@pytest.mark.parametrize("flag", ["--autopilot", "--sensor"])
def test_unknown_choice_exits_2(flag: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["replan", "small", flag, "betaflight"])
    assert exc.value.code == 2
    assert flag in capsys.readouterr().err


def test_comms_scenario_in_lockstep_needs_every_uav_here(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    small = Path(__file__).parents[2] / "mission_planner" / "scenarios" / "small.toml"
    sc = tmp_path / "comms.toml"
    sc.write_text(small.read_text() + "\n[comms]\nlatency_s = 1.0\n")
    assert main(["replan", str(sc), "--lockstep", "--uav", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--uav" in err and "[comms]" in err, err
