"""UDP port probe and flag-naming bind, on loopback."""

from __future__ import annotations

import pytest

from mavlink_bridge.udp import bind_udp, udp_port_free
from mission_planner.errors import InputError


def test_a_bound_port_is_not_free_and_is_free_again_once_closed() -> None:
    sock = bind_udp(("127.0.0.1", 0), "--x 127.0.0.1:0")
    port = sock.getsockname()[1]
    assert not udp_port_free(port)
    sock.close()
    assert udp_port_free(port)


def test_a_port_in_use_is_one_line_naming_the_flag() -> None:
    sock = bind_udp(("127.0.0.1", 0), "--x", rcvbuf=1 << 16)
    port = sock.getsockname()[1]
    try:
        with pytest.raises(InputError) as err:
            bind_udp(("127.0.0.1", port), f"--swarm-bind 127.0.0.1:{port}")
    finally:
        sock.close()
    msg = str(err.value)
    assert msg.startswith(f"--swarm-bind 127.0.0.1:{port}: ") and "\n" not in msg
    assert "in use" in msg.lower()
