"""Every command's bad values: one line naming the flag (or file), exit code 2, no traceback.

Run in process through mavplan.cli.main (argparse's own errors raise SystemExit(2) after
its usage line); the exit behaviour of the real process is shown once per kind by
subprocess.
"""

from __future__ import annotations

import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from mavplan.cli import COMPILE_NOTICE, main

pytestmark = pytest.mark.timeout(120)

# placeholders in the tables: FILE (an existing plain file), MISSING (no such path),
# PLAN (an existing .plan file)
COMMON_PLANNER = [
    (["--criterion", "safest"], "--criterion"),
    (["--psi", "0"], "--psi"),
    (["--psi", "x"], "--psi"),
    (["--cost", "cubic"], "--cost"),
    (["--w-step", "0"], "--w-step"),
    (["--w-step", "1.5"], "--w-step"),
]
LINK = [
    (["--link-loss", "2"], "--link-loss"),
    (["--link-dup", "-0.1"], "--link-dup"),
    (["--link-reorder", "1.5"], "--link-reorder"),
    (["--link-latency-ms", "-1"], "--link-latency-ms"),
    (["--link-jitter-ms", "-1"], "--link-jitter-ms"),
    (["--link-bandwidth", "0"], "--link-bandwidth"),
    (["--link-loss", "lots"], "--link-loss"),
]
URL = "udpin:127.0.0.1:9"

CASES: list[tuple[list[str], str]] = [
    (["scenarios", "extra"], "unrecognized arguments: extra"),
    (["nosuchcommand"], "nosuchcommand"),
    (["-v", "plan"], "SCENARIO"),
    # plan
    (["plan", "nosuch"], "nosuch"),
    (["plan", "MISSING.toml"], "MISSING.toml"),
    (["plan", "small", "--w", "x"], "--w"),
    (["plan", "small", "--w", "1.5"], "--w"),
    (["plan", "small", "--bound", "0.9"], "--bound"),
    (["plan", "small", "--w", "0.5", "--bound", "1.2"], "--bound"),
    (["plan", "small", "--out", "FILE"], "--out"),
    (["plan", "small", "--autopilot", "inav"], "--autopilot"),
    *[(["plan", "small", *f], n) for f, n in COMMON_PLANNER],
    # simulate
    (["simulate", "nosuch"], "nosuch"),
    (["simulate", "small", "--w", "2"], "--w"),
    (["simulate", "small", "--bound", "0.5"], "--bound"),
    (["simulate", "small", "--seed", "x"], "--seed"),
    (["simulate", "small", "--figures", "FILE"], "--figures"),
    *[(["simulate", "small", *f], n) for f, n in COMMON_PLANNER],
    # convert / check
    (["convert", "MISSING.plan", "out.plan"], "MISSING.plan"),
    (["convert", "in.kml", "out.plan"], "IN"),
    (["convert", "PLAN", "out.gpx"], "OUT"),
    (["convert", "PLAN", "out.plan", "--autopilot", "inav"], "--autopilot"),
    (["convert", "PLAN"], "OUT"),
    (["check", "MISSING.plan"], "MISSING.plan"),
    (["check", "mission.kml"], "mission.kml"),
    (["check", "PLAN", "--autopilot", "inav"], "--autopilot"),
    # sitl (refused before any port is bound)
    (["sitl", "nosuch"], "nosuch"),
    (["sitl", "small", "--speedup", "0"], "--speedup"),
    (["sitl", "small", "--speedup", "x"], "--speedup"),
    (["sitl", "small", "--model", "jet"], "--model"),
    (["sitl", "small", "--seed", "x"], "--seed"),
    (["sitl", "small", "--base-port", "0"], "--base-port"),
    (["sitl", "small", "--base-port", "65534"], "--base-port"),
    (["sitl", "small", "--remote-base-port", "65535"], "--remote-base-port"),
    (["sitl", "small", "--gcs-link", "--gcs-base-port", "0"], "--gcs-base-port"),
    (["sitl", "small", "--gcs-port", "0"], "--gcs-port"),
    (["sitl", "small", "--telemetry-cap", "0"], "--telemetry-cap"),
    (["sitl", "small", "--dt", "0"], "--dt"),
    (["sitl", "small", "--dt", "2"], "--dt"),
    (["sitl", "small", "--protocol-clock", "moon"], "--protocol-clock"),
    (["sitl", "small", "--duration", "0"], "--duration"),
    (["sitl", "small", "--status-every", "0"], "--status-every"),
    (["sitl", "small", "--status-every", "nan"], "--status-every"),
    (["sitl", "small", "--key", "MISSING.key"], "MISSING.key"),
    (["sitl", "small", "--link-range", "100"], "--link-range"),
    *[(["sitl", "small", *f], n) for f, n in LINK],
    # upload / download (refused before any vehicle is looked for)
    (["upload", "MISSING.plan", "--connect", URL], "MISSING.plan"),
    (["upload", "mission.kml", "--connect", URL], "mission.kml"),
    (["upload", "PLAN"], "--connect"),
    (["upload", "PLAN", "--connect", "udp:nowhere"], "--connect"),
    (["upload", "PLAN", "--connect", URL, "--type", "survey"], "--type"),
    (["upload", "PLAN", "--connect", URL, "--key", "MISSING.key"], "MISSING.key"),
    (["upload", "PLAN", "--connect", URL, "--target-system", "0"], "--target-system"),
    (["upload", "PLAN", "--connect", URL, "--target-component", "300"], "--target-component"),
    (["upload", "PLAN", "--connect", URL, "--system-id", "0"], "--system-id"),
    (["upload", "PLAN", "--connect", URL, "--timeout", "0"], "--timeout"),
    (["upload", "PLAN", "--connect", URL, "--timeout", "x"], "--timeout"),
    (["download", "--connect", URL], "-o"),
    (["download", "-o", "out.kml", "--connect", URL], "-o"),
    (["download", "-o", "out.plan", "--connect", "tcp:"], "--connect"),
    (["download", "-o", "out.plan", "--connect", URL, "--timeout", "-1"], "--timeout"),
    (["download", "-o", "out.plan", "--connect", URL, "--type", "survey"], "--type"),
    (["download", "-o", "out.plan", "--connect", URL, "--key", "MISSING.key"], "MISSING.key"),
    (["download", "-o", "out.plan", "--connect", URL, "--target-system", "256"],
     "--target-system"),
    # link
    (["link", "--listen", "nowhere", "--to", "127.0.0.1:9"], "--listen"),
    (["link", "--listen", "127.0.0.1:0", "--to", "127.0.0.1:99999"], "--to"),
    (["link", "--listen", "127.0.0.1:0"], "--to"),
    (["link", "--listen", "127.0.0.1:0", "--to", "127.0.0.1:9", "--duration", "0"],
     "--duration"),
    (["link", "--listen", "127.0.0.1:0", "--to", "127.0.0.1:9", "--seed", "x"], "--seed"),
    *[(["link", "--listen", "127.0.0.1:0", "--to", "127.0.0.1:9", *f], n) for f, n in LINK],
    # replan (refused before any agent starts)
    (["replan", "nosuch"], "nosuch"),
    (["replan", "small", "--connect-base", "80"], "--connect-base"),
    (["replan", "small", "--swarm-port", "65534"], "--swarm-port"),
    (["replan", "small", "--key", "MISSING.key"], "MISSING.key"),
    (["replan", "small", "--state", "FILE"], "--state"),
    (["replan", "small", "--missions-dir", "FILE"], "--missions-dir"),
    (["replan", "small", "--tlog-dir", "FILE"], "--tlog-dir"),
    (["replan", "small", "--w", "3"], "--w"),
    (["replan", "small", "--bound", "0.1"], "--bound"),
    (["replan", "small", "--status-every", "0"], "--status-every"),
    *[(["replan", "small", *f], n) for f, n in COMMON_PLANNER + LINK],
    # demo (refused before the SITL or the daemon is started)
    (["demo", "nosuch"], "nosuch"),
    (["demo", "small", "--w", "-0.5"], "--w"),
    (["demo", "small", "--bound", "0"], "--bound"),
    (["demo", "small", "--speedup", "0"], "--speedup"),
    (["demo", "small", "--timeout", "0"], "--timeout"),
    (["demo", "small", "--out", "FILE"], "--out"),
    (["demo", "small", "--model", "jet"], "--model"),
    (["demo", "small", "--base-port", "x"], "--base-port"),
    (["demo", "small", "--seed", "x"], "--seed"),
    *[(["demo", "small", *f], n) for f, n in COMMON_PLANNER],
]


@pytest.fixture
def files(tmp_path: Path) -> dict[str, str]:
    from mission_planner.plan_file import make_plan, write_plan
    from tests.mavlink_bridge.helpers import make_mission

    plain = tmp_path / "plain.file"
    plain.write_text("not a folder\n", "utf-8")
    plan = tmp_path / "m.plan"
    write_plan(plan, make_plan(make_mission(3), (47.0, 8.0, 400.0), "px4"))
    return {"FILE": str(plain), "PLAN": str(plan), "MISSING": str(tmp_path / "missing")}


def _argv(argv: list[str], files: dict[str, str]) -> list[str]:
    out = []
    for a in argv:
        for key, value in files.items():
            if a == key or a.startswith(key + "."):
                a = value + a[len(key):]
        out.append(a)
    return out


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    # a fresh install says once that it compiles the search kernels: progress, not an error
    err = "".join(line for line in err.splitlines(keepends=True) if COMPILE_NOTICE not in line)
    return rc, out, err


@pytest.mark.parametrize(("argv", "needle"), CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_value_is_one_line_naming_it_exit_2(argv: list[str], needle: str,
                                               files: dict[str, str],
                                               capsys: pytest.CaptureFixture[str]) -> None:
    argv = _argv(argv, files)
    needle = _argv([needle], files)[0]
    rc, out, err = _run(argv, capsys)
    assert rc == 2, (out, err)
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if ": error: " in line]
    assert len(errors) == 1, err
    assert needle in errors[0], err
    # one line: ours alone, or argparse's usage and then its error line
    assert err.strip().splitlines()[-1] == errors[0]
    if not err.startswith("usage: "):
        assert err.count("\n") == 1 and err.startswith("mavplan: error: "), err


def test_no_command_prints_the_commands_and_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _run([], capsys)
    assert rc == 2
    for command in ("scenarios", "plan", "simulate", "convert", "check", "upload",
                    "download", "link", "sitl", "replan", "demo"):
        assert command in out
    assert "Traceback" not in err


@pytest.fixture
def busy_port() -> Iterator[int]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield int(s.getsockname()[1])
    s.close()


def test_link_bind_failure_is_one_line(busy_port: int,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(["link", "--listen", f"127.0.0.1:{busy_port}", "--to", "127.0.0.1:9",
                       "--duration", "1"], capsys)
    assert rc == 2
    assert err.startswith(f"mavplan: error: --listen 127.0.0.1:{busy_port}: ")
    assert err.count("\n") == 1


def test_sitl_bind_failure_is_one_line(busy_port: int,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(["sitl", "small", "--base-port", str(busy_port), "--duration", "1"],
                      capsys)
    assert rc == 2
    assert err.startswith(f"mavplan: error: --base-port {busy_port}: cannot bind")
    assert err.count("\n") == 1


@pytest.mark.parametrize("argv", [["upload", "missing.plan", "--connect", URL], []],
                         ids=["upload", "no command"])
def test_the_process_exits_2(argv: list[str], tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "mavplan", *argv], capture_output=True,
                       text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    if argv:
        assert r.stderr.count("\n") == 1 and r.stderr.startswith("mavplan: error: ")
