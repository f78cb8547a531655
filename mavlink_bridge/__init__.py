"""Ground/companion side of the wire: dialect, connections, signing, mission client,
observation messages and the fake link.

MAVLink 2 is forced here, before any submodule can import pymavlink.mavutil: without
MAVLINK20=1 mavutil starts in MAVLink 1, which cannot carry mission_type
(docs/protocol.md#1-dialect).
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"
