"""UDP sockets bound on demand: whether a port is free now, and a bind that fails as one
line naming the flag that gave the address (the daemon's swarm and ground sockets)."""

from __future__ import annotations

import socket

from mission_planner.errors import InputError

__all__ = ["bind_udp", "udp_port_free"]


def udp_port_free(port: int, host: str = "127.0.0.1") -> bool:
    """True if a UDP socket can bind (`host`, `port`) now (the probe closes it again)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((host, port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def bind_udp(address: tuple[str, int], what: str, rcvbuf: int | None = None) -> socket.socket:
    """A non-blocking UDP socket bound to `address`.

    Parameters
    ----------
    address : tuple of (str, int)
        Host and port (0: any free port).
    what : str
        The flag and value the address came from (`--swarm-bind 127.0.0.1:14600`): the
        error message starts with it.
    rcvbuf : int, optional
        Receive buffer size to ask for before binding.

    Returns
    -------
    socket.socket
        The bound socket.

    Raises
    ------
    InputError
        The address cannot be bound (in use, not a local address): `what: reason`.
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if rcvbuf is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    try:
        sock.bind(address)
    except OSError as exc:
        sock.close()
        raise InputError(f"{what}: {exc.strerror or exc}") from None
    sock.setblocking(False)
    return sock
