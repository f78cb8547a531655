"""Sensor sources of an agent: where its own vehicle's observations come from.

A SensorSource sees every message from the agent's vehicle and returns the sensor reports
they complete, numbered as this agent's observations (observer = the agent's id):

* VehicleSensor: the vehicle reports itself (TUNNEL observation payloads, as mavplan's
  SITL sends them, or a companion computer's camera pipeline would).
* EmulatedSensor: the vehicle only flies; the agent follows its GLOBAL_POSITION_INT and
  reads the scenario's ground truth with the shared sensor model
  (mission_planner.sensing, the same code as the SITL's sensor). The stand-in for a
  camera: another source replaces it by implementing SensorSource.
* AutoSensor (`--sensor auto`): the vehicle's reports if it sends any within a short window
  after arming, else the emulated sensor, fed the positions seen since arming.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from typing import Any

from mavlink_bridge.observations import (
    KIND_REPORT,
    PAYLOAD_TYPE_OBSERVATION,
    Observation,
    ObservationReceiver,
    ReceiverStats,
)
from mission_planner.geodesy import georef_for
from mission_planner.scenario import Cell, Scenario
from mission_planner.sensing import CellSensor, Reading, grid_velocity

log = logging.getLogger(__name__)

SENSOR_CHOICES = ("auto", "vehicle", "emulated")
AUTO_WINDOW_S = 5.0           # vehicle seconds after arming without a report: emulate
POSITION_INTERVAL_S = 0.1     # GLOBAL_POSITION_INT rate the emulated sensor asks for


class SensorSource(ABC):
    """Turns the vehicle's messages into this agent's own observations."""

    name = ""

    def __init__(self, agent_id: int, first_seq: int = 0) -> None:
        self.agent_id = agent_id
        self.next_seq = first_seq

    @abstractmethod
    def on_message(self, msg: Any, flying: bool) -> list[Observation]:
        """Reports completed by `msg` (any message from the vehicle's system); `flying`:
        the vehicle flies its mission now (armed, in the mission mode)."""

    def at_centre(self, cell: Cell, time_s: float) -> list[Observation]:
        """A lockstep step says the vehicle is over the centre of `cell` at `time_s`, with
        simulated time held: no later position comes until it is acknowledged."""
        return []

    def goal_reached(self, cell: Cell, time_s: float) -> list[Observation]:
        """The vehicle reached its goal waypoint (in `cell`, at vehicle time `time_s`)."""
        return []

    @property
    def wants_positions(self) -> bool:
        """True if it needs GLOBAL_POSITION_INT at POSITION_INTERVAL_S."""
        return False

    def receiver_stats(self) -> ReceiverStats:
        """What the vehicle's reports went through (nothing for an emulated sensor)."""
        return ReceiverStats()

    def _number(self, time_ms: int, cells: tuple[tuple[Cell, bool], ...]) -> Observation:
        obs = Observation(self.agent_id, self.next_seq, time_ms & 0xFFFFFFFF, cells,
                          KIND_REPORT)
        self.next_seq += 1
        return obs


class VehicleSensor(SensorSource):
    """Reports the vehicle sends in TUNNEL messages (mavlink_bridge.observations)."""

    name = "vehicle"

    def __init__(self, agent_id: int, grid_size: tuple[int, int], first_seq: int = 0) -> None:
        super().__init__(agent_id, first_seq)
        self.rx = ObservationReceiver(grid_size=grid_size)
        self.reports = 0

    def receiver_stats(self) -> ReceiverStats:
        return self.rx.stats

    def on_message(self, msg: Any, flying: bool) -> list[Observation]:
        if msg.get_type() != "TUNNEL" or int(msg.payload_type) != PAYLOAD_TYPE_OBSERVATION:
            return []
        obs = self.rx.handle_message(msg)
        if obs is None or obs.observer != msg.get_srcSystem():
            return []
        self.reports += 1
        # the vehicle numbers its reports; as the agent's observer id they keep that order
        self.next_seq = max(self.next_seq, obs.seq + 1)
        return [Observation(self.agent_id, obs.seq, obs.time_ms, obs.cells, obs.kind)]


class EmulatedSensor(SensorSource):
    """The shared sensor model fed with the vehicle's reported positions."""

    name = "emulated"

    def __init__(self, scenario: Scenario, agent_id: int, seed: int,
                 first_seq: int = 0) -> None:
        super().__init__(agent_id, first_seq)
        self.grid = scenario.grid
        self.georef = georef_for(scenario.grid)
        self.model = CellSensor(scenario, agent_id, seed, max_shift_s=2 * POSITION_INTERVAL_S)
        self._flying = False

    @property
    def wants_positions(self) -> bool:
        return True

    def on_message(self, msg: Any, flying: bool) -> list[Observation]:
        if msg.get_type() != "GLOBAL_POSITION_INT":
            return []
        if not flying:
            readings = self.model.stop() if self._flying else []
            self._flying = False
            return self._observations(readings)
        self._flying = True
        u, v = self.georef.latlon_to_grid(int(msg.lat) / 1e7, int(msg.lon) / 1e7)
        vu, vv = grid_velocity(int(msg.vx) / 100.0, int(msg.vy) / 100.0,
                               self.grid.heading_deg, self.grid.cell_size_m)
        return self._observations(self.model.sample(int(msg.time_boot_ms) / 1000.0,
                                                    float(u), float(v), vu, vv))

    def goal_reached(self, cell: Cell, time_s: float) -> list[Observation]:
        return self._observations(self.model.goal(cell, time_s))

    def at_centre(self, cell: Cell, time_s: float) -> list[Observation]:
        # the pass is complete (as at the goal): report it now, not on the next position
        return self._observations(self.model.goal(cell, time_s))

    def _observations(self, readings: list[Reading]) -> list[Observation]:
        return [self._number(round(r.time_s * 1000), r.cells) for r in readings]


class AutoSensor(SensorSource):
    """The vehicle's own reports if any arrive within AUTO_WINDOW_S (vehicle time) of
    arming, else the emulated sensor (replaying the positions seen since arming)."""

    name = "auto"

    def __init__(self, vehicle: VehicleSensor, emulated: EmulatedSensor,
                 window_s: float = AUTO_WINDOW_S) -> None:
        super().__init__(vehicle.agent_id, vehicle.next_seq)
        self.vehicle = vehicle
        self.emulated = emulated
        self.window_s = window_s
        self.chosen: SensorSource | None = None
        self._since: float | None = None
        self._held: list[tuple[Any, bool]] = []

    @property
    def wants_positions(self) -> bool:
        return self.chosen is None or self.chosen.wants_positions

    def on_message(self, msg: Any, flying: bool) -> list[Observation]:
        if self.chosen is not None:
            return self.chosen.on_message(msg, flying)
        out = self.vehicle.on_message(msg, flying)
        if out:
            self.chosen = self.vehicle
            log.info("uav agent %d: the vehicle sends sensor reports; using them",
                     self.agent_id)
            return out
        if msg.get_type() != "GLOBAL_POSITION_INT":
            return []
        t = int(msg.time_boot_ms) / 1000.0
        if flying and self._since is None:
            self._since = t
        if self._since is None:
            return []
        self._held.append((msg, flying))
        if t - self._since < self.window_s:
            return []
        log.warning("agent %d: no sensor reports from the vehicle %.0f s after arming; "
                    "emulating the sensor from its positions", self.agent_id, self.window_s)
        self.chosen = self.emulated
        self.emulated.next_seq = max(self.emulated.next_seq, self.vehicle.next_seq)
        out = []
        for m, f in self._held:
            out += self.emulated.on_message(m, f)
        self._held = []
        return out

    def at_centre(self, cell: Cell, time_s: float) -> list[Observation]:
        return self.chosen.at_centre(cell, time_s) if self.chosen is not None else []

    def goal_reached(self, cell: Cell, time_s: float) -> list[Observation]:
        return self.chosen.goal_reached(cell, time_s) if self.chosen is not None else []

    def receiver_stats(self) -> ReceiverStats:
        return self.vehicle.rx.stats

    @property
    def name_now(self) -> str:
        return self.chosen.name if self.chosen is not None else "auto (undecided)"


def make_sensor(choice: str, scenario: Scenario, agent_id: int, seed: int,
                first_seq: int = 0) -> SensorSource:
    """The SensorSource for `--sensor` `choice` (one of SENSOR_CHOICES).

    Raises
    ------
    ValueError
        Unknown choice.
    """
    grid_size = (scenario.grid.nx, scenario.grid.ny)
    if choice == "vehicle":
        return VehicleSensor(agent_id, grid_size, first_seq)
    if choice == "emulated":
        return EmulatedSensor(scenario, agent_id, seed, first_seq)
    if choice == "auto":
        return AutoSensor(VehicleSensor(agent_id, grid_size, first_seq),
                          EmulatedSensor(scenario, agent_id, seed, first_seq))
    raise ValueError(f"sensor must be one of {', '.join(SENSOR_CHOICES)}, got {choice!r}")


__all__ = ["SENSOR_CHOICES", "AutoSensor", "EmulatedSensor", "SensorSource", "VehicleSensor",
           "make_sensor"]
