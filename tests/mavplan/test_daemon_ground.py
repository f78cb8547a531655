"""The ground link (mavplan.daemon.ground): one UDP socket, agents as component 191, real
UDP on 127.0.0.1."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from mavlink_bridge.connection import MavConnection, open_connection
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.signing import SigningConfig
from mavplan.daemon.ground import COMPONENT_ID, GroundLink, parse_gcs_urls
from mavplan.procs import free_port_blocks
from mission_planner.errors import InputError


def _until(cond: Callable[[], Any], timeout: float = 10.0, pump: Callable[[], Any] = None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pump is not None:
            pump()
        got = cond()
        if got:
            return got
        time.sleep(0.01)
    return None


@pytest.fixture
def gcs_port() -> int:
    return free_port_blocks(1)[0]


def _gcs(port: int, signing: SigningConfig | None = None) -> MavConnection:
    return open_connection(f"udpin:127.0.0.1:{port}", 245, 190, signing)


def _link(port: int, signing: SigningConfig | None = None) -> Iterator[GroundLink]:
    link = GroundLink([f"udpout:127.0.0.1:{port}"], signing)
    link.component(1)
    link.component(2)
    link.start()
    return link


def _heartbeats(gcs: MavConnection, n: int, timeout: float = 10.0) -> dict[tuple[int, int], Any]:
    seen: dict[tuple[int, int], Any] = {}
    end = time.monotonic() + timeout
    while len(seen) < n and time.monotonic() < end:
        m = gcs.recv(0.2)
        if m is not None and m.get_type() == "HEARTBEAT":
            seen[(m.get_srcSystem(), m.get_srcComponent())] = m
    return seen


def test_each_agent_has_its_own_heartbeat_as_onboard_controller(gcs_port):
    gcs = _gcs(gcs_port)
    link = _link(gcs_port)
    try:
        seen = _heartbeats(gcs, 2)
        assert set(seen) == {(1, COMPONENT_ID), (2, COMPONENT_ID)}
        assert all(int(m.type) == mavlink.MAV_TYPE_ONBOARD_CONTROLLER for m in seen.values())
    finally:
        link.stop()
        gcs.close()


def test_messages_reach_only_the_component_they_are_addressed_to(gcs_port):
    gcs = _gcs(gcs_port)
    link = _link(gcs_port)
    a, b = link.components
    try:
        _heartbeats(gcs, 1)   # the GCS now knows where the link is
        gcs.mav.param_request_list_send(2, COMPONENT_ID)
        gcs.mav.param_request_list_send(2, mavlink.MAV_COMP_ID_AUTOPILOT1)   # not ours
        got = _until(b.poll)
        assert got and [m.get_type() for m in got] == ["PARAM_REQUEST_LIST"]
        gcs.mav.param_request_list_send(0, 0)   # broadcast: everybody
        assert _until(a.poll) and _until(b.poll)
        assert a.poll() == [] and link.unaddressed >= 1
    finally:
        link.stop()
        gcs.close()


def test_replies_to_a_udpin_ground_station_go_back_to_it(gcs_port):
    link = GroundLink([f"udpin:127.0.0.1:{gcs_port}"])
    c = link.component(3)
    link.start()
    gcs = open_connection(f"udpout:127.0.0.1:{gcs_port}", 245, 190)
    try:
        gcs.mav.param_request_list_send(3, COMPONENT_ID)
        assert _until(c.poll)
        c.statustext("hello")
        got = _until(lambda: (m := gcs.recv(0.1)) is not None and m.get_type() == "STATUSTEXT"
                     and m)
        assert got and got.text.rstrip("\0") == "hello"
    finally:
        link.stop()
        gcs.close()


def test_signed_link_drops_unsigned_messages(gcs_port):
    key = SigningConfig(os.urandom(32))
    plain = _gcs(gcs_port)
    link = _link(gcs_port, key)
    try:
        hb = _heartbeats(plain, 1)
        assert hb and next(iter(hb.values()))._signed is False   # no key: checked nowhere
        assert _until(lambda: plain.stats.signed_unchecked > 0, pump=lambda: plain.recv(0.1))
        plain.mav.param_request_list_send(1, COMPONENT_ID)
        assert _until(lambda: link.stats.unsigned > 0)
        assert link.components[0].poll() == []
    finally:
        link.stop()
        plain.close()
    signed = _gcs(gcs_port, key)
    link = _link(gcs_port, key)
    try:
        _heartbeats(signed, 1)
        signed.mav.param_request_list_send(1, COMPONENT_ID)
        assert _until(link.components[0].poll)
    finally:
        link.stop()
        signed.close()


@pytest.mark.parametrize("urls,field", [(["tcp:127.0.0.1:5760"], "tcp"),
                                        (["udpin:127.0.0.1:1", "udpin:127.0.0.1:2"], "udpin"),
                                        (["udpout:no.such.host.invalid:14550"], "host")])
def test_bad_gcs_urls_name_the_flag(urls, field):
    with pytest.raises(InputError, match="--gcs") as e:
        parse_gcs_urls(urls)
    assert field in str(e.value)
