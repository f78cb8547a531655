"""Ground/companion side of the wire: dialect, connections, signing, mission client,
observation messages and the fake link.

MAVLink 2 is forced here, before any submodule can import pymavlink.mavutil: without
MAVLINK20=1 mavutil starts in MAVLink 1, which cannot carry mission_type
(docs/protocol.md#1-dialect).
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from typing import TYPE_CHECKING  # noqa: E402  (after MAVLINK20)

from mission_planner.lazy_exports import install  # noqa: E402

if TYPE_CHECKING:
    from mavlink_bridge.connection import MavConnection, open_connection
    from mavlink_bridge.mission_client import (
        MissionClient,
        MissionError,
        MissionTimeout,
        MissionTransferError,
        UploadResult,
    )
    from mavlink_bridge.signing import SigningConfig

_WHERE = {
    "MissionClient": "mission_client", "MissionError": "mission_client",
    "MissionTimeout": "mission_client", "MissionTransferError": "mission_client",
    "UploadResult": "mission_client",
    "MavConnection": "connection", "open_connection": "connection",
    "SigningConfig": "signing",
}

__all__ = ["MavConnection", "MissionClient", "MissionError", "MissionTimeout",
           "MissionTransferError", "SigningConfig", "UploadResult", "open_connection"]



__getattr__, __dir__ = install(__name__, _WHERE)  # PEP 562: no dialect until first use
