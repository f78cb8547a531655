"""A vehicle side we did not write: MAVSDK 4.1's MissionRawServer in a process of its own.

Run as ``python tests/mavlink_bridge/mavsdk_autopilot.py PORT``: it sends to
``udpout://127.0.0.1:PORT``, prints ``ready`` once the server component exists,
and serves missions until its standard input closes. MAVSDK is native code; in
its own process a crash of it is a dead child the test can see and name, not a
dead pytest worker.
"""

from __future__ import annotations

import sys


def main(port: int) -> None:
    from mavsdk import ComponentType
    from mavsdk.mavsdk import Configuration, Mavsdk
    from mavsdk.plugins.mission_raw_server import MissionRawServer

    veh = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    try:
        veh.add_any_connection_with_handle(f"udpout://127.0.0.1:{port}")
        server = MissionRawServer(veh.server_component(0))
        print("ready", flush=True)
        sys.stdin.read()  # until the test closes our stdin (or kills us)
        server.destroy()
    finally:
        veh.destroy()


if __name__ == "__main__":
    main(int(sys.argv[1]))
