"""The shared-data fixtures: skip naming what is missing, fail instead when CI requires it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REQUIRE_SHARED, SHARED

PROBE = '''
def test_reads_reference_data(shared_file):
    assert shared_file("data/qgc/qgroundcontrol_sample.plan").read_text()
'''


def _run_probe(tmp_path: Path, require: str | None) -> subprocess.CompletedProcess[str]:
    """pytest on a copy of tests/conftest.py in a clone whose ../shared/ does not exist."""
    clone = tmp_path / "clone"
    (clone / "tests").mkdir(parents=True)
    shutil.copy(Path(__file__).with_name("conftest.py"), clone / "tests" / "conftest.py")
    (clone / "tests" / "test_probe.py").write_text(PROBE, "utf-8")
    (clone / "pytest.ini").write_text("[pytest]\n", "utf-8")
    assert not (clone.parent / "shared").exists()
    env = {k: v for k, v in os.environ.items() if k != REQUIRE_SHARED}
    if require is not None:
        env[REQUIRE_SHARED] = require
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider",
                           "tests"], cwd=clone, env=env, capture_output=True, text=True,
                          timeout=120)


def test_missing_reference_data_skips_naming_the_file(tmp_path: Path) -> None:
    r = _run_probe(tmp_path, None)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 skipped" in r.stdout
    assert "qgroundcontrol_sample.plan not present" in r.stdout


def test_missing_reference_data_fails_when_required(tmp_path: Path) -> None:
    r = _run_probe(tmp_path, "1")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "1 failed" in r.stdout
    assert f"{REQUIRE_SHARED} is set but" in r.stdout
    assert "qgroundcontrol_sample.plan not present" in r.stdout


def test_ci_requires_the_reference_data() -> None:
    ci = (Path(__file__).resolve().parents[1] / ".ci" / "run").read_text("utf-8")
    assert f"export {REQUIRE_SHARED}=1" in ci


def test_reference_data_is_there_when_required() -> None:
    if os.environ.get(REQUIRE_SHARED, "") in ("", "0"):
        pytest.skip(f"{REQUIRE_SHARED} not set (only CI insists on ../shared/)")
    assert (SHARED / "data" / "qgc" / "qgroundcontrol_sample.plan").is_file()
    assert (SHARED / "data" / "qgc" / "qgroundcontrol_sample_with_survey.plan").is_file()


def test_free_udp_block_gives_consecutive_bindable_ports() -> None:
    import socket

    from tests.conftest import free_udp_block

    base = free_udp_block(4)
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(4)]
    try:
        for k, s in enumerate(socks):
            s.bind(("127.0.0.1", base + k))
    finally:
        for s in socks:
            s.close()
