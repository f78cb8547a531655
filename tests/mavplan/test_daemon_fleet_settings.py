"""Fleet-wide and per-vehicle planner changes at one agent (mavplan.daemon.fleet_settings)."""

from __future__ import annotations

from mavlink_bridge.planner_share import SharedSettings
from mavplan.daemon.fleet_settings import FleetSettings
from mission_planner.scenario import PlannerConfig


def test_fleet_change_is_stamped_above_the_highest_seen():
    fs = FleetSettings(2, PlannerConfig(w=1.0))
    fs.on_shared(SharedSettings(5, 4, PlannerConfig(w=0.5)))
    s = fs.fleet(PlannerConfig(w=0.2))
    assert s.key == (6, 2) and fs.config == PlannerConfig(w=0.2)


def test_older_or_repeated_share_changes_nothing():
    fs = FleetSettings(1, PlannerConfig(w=1.0))
    assert fs.on_shared(SharedSettings(3, 2, PlannerConfig(w=0.3))) == PlannerConfig(w=0.3)
    assert fs.on_shared(SharedSettings(3, 2, PlannerConfig(w=0.3))) is None
    assert fs.on_shared(SharedSettings(2, 5, PlannerConfig(w=0.9))) is None
    assert fs.config == PlannerConfig(w=0.3)


def test_latest_wins_whatever_the_order_of_arrival():
    changes = [SharedSettings(1, 3, PlannerConfig(w=0.1)), SharedSettings(2, 1, PlannerConfig(
        bound=1.4)), SharedSettings(2, 2, PlannerConfig(w=0.7))]
    ends = set()
    for order in ([0, 1, 2], [2, 1, 0], [1, 2, 0, 2, 1]):
        fs = FleetSettings(9, PlannerConfig())
        for i in order:
            fs.on_shared(changes[i])
        ends.add(fs.config)
    assert ends == {PlannerConfig(w=0.7)}


def test_later_fleet_change_overrides_a_per_vehicle_one():
    fs = FleetSettings(1, PlannerConfig(w=1.0))
    fs.local(PlannerConfig(w=0.0))
    assert fs.on_shared(SharedSettings(1, 2, PlannerConfig(w=0.5))) == PlannerConfig(w=0.5)


def test_record_restores_settings_and_stamp():
    fs = FleetSettings(1, PlannerConfig(w=1.0))
    fs.fleet(PlannerConfig(bound=1.3))
    fs.local(PlannerConfig(bound=1.3, criterion="distance"))
    back = FleetSettings(1, PlannerConfig(w=1.0))
    back.restore(fs.record())
    assert back.config == fs.config and back.key == (1, 1)
    assert back.on_shared(SharedSettings(1, 1, PlannerConfig(w=0.0))) is None


def test_resend_only_when_holding_a_fleet_change_and_due():
    fs = FleetSettings(1, PlannerConfig())
    assert fs.resend_due(10.0) is None
    fs.fleet(PlannerConfig(w=0.4))
    assert fs.resend_due(10.0) is not None
    assert fs.resend_due(10.5) is None
    assert fs.resend_due(11.1) is not None
