"""`mavplan sitl SCENARIO`: one simulated PX4-style vehicle per UAV (sitl/cli.py)."""

from __future__ import annotations

from typing import Any

from sitl.cli import register_into


def register(sub: Any) -> None:
    register_into(sub)
