"""`mavplan link`: a lossy UDP proxy between two loopback ports (mavlink_bridge.link).

Put it between a GCS and a vehicle to try transfers over a bad radio: the GCS talks to
--listen, the proxy forwards to --to and sends the answers back.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading
from typing import Any

from mavlink_bridge.link import UdpLinkProxy, add_link_arguments, link_config_from_args
from mission_planner.errors import InputError

log = logging.getLogger(__name__)


def register(sub: Any) -> None:
    p = sub.add_parser("link", help="lossy UDP proxy (fake radio link) between two ports",
                       description="Forward UDP datagrams between --listen and --to with "
                                   "seeded loss, duplication, reordering, latency and a "
                                   "bandwidth limit in each direction.")
    p.add_argument("--listen", required=True, metavar="HOST:PORT",
                   help="address the proxy receives on (point the GCS or vehicle here)")
    p.add_argument("--to", required=True, metavar="HOST:PORT",
                   help="address datagrams are forwarded to")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds (default: until Ctrl-C)")
    add_link_arguments(p)
    p.set_defaults(func=cmd_link)


def parse_address(text: str, flag: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise InputError(f"{flag} {text!r}: expected HOST:PORT, e.g. 127.0.0.1:14540")
    return host, int(port)


def cmd_link(args: argparse.Namespace) -> int:
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"--duration {args.duration:g}: must be > 0 s")
    listen = parse_address(args.listen, "--listen")
    to = parse_address(args.to, "--to")
    cfg = link_config_from_args(args)
    try:
        proxy = UdpLinkProxy(listen, to, cfg)
    except OSError as exc:
        raise InputError(f"--listen {args.listen}: {exc.strerror or exc}") from None
    host, port = proxy.listen_address
    print(f"link {host}:{port} -> {to[0]}:{to[1]}  loss {cfg.loss:g} dup {cfg.dup:g} "
          f"reorder {cfg.reorder:g} latency {cfg.latency_ms:g} ms"
          + (f" bandwidth {cfg.bandwidth_bps:g} bit/s" if cfg.bandwidth_bps else "")
          + f" seed {cfg.seed}", flush=True)
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    proxy.start()
    try:
        stop.wait(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        proxy.stop()
        signal.signal(signal.SIGTERM, previous)
    f, b = proxy.forward.stats, proxy.backward.stats
    print(f"forward: {f.sent} in, {f.delivered} out, {f.dropped} lost, {f.duplicated} "
          f"duplicated; back: {b.sent} in, {b.delivered} out, {b.dropped} lost, "
          f"{b.duplicated} duplicated", file=sys.stderr)
    return 0
