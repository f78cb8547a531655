"""Sensor and threat models of a flown vehicle (docs/model.md, sensing and lethality).

The sensor itself is `mission_planner.sensing` (one model for the SITL and the daemon's
emulated sensor): the vehicle feeds it its physics state. What is SITL-only is here: in
lethal mode, entering a cell (every sensed cell but the start one) shoots the vehicle down
with probability P_s of that cell from the TRUE agents (eq. 2). Each vehicle has its own
generators seeded from (seed, system id), one for sensor noise and one for lethality, so
that enabling one does not change the other's draws.
"""

from __future__ import annotations

import random

from mission_planner.habitat import truth_danger
from mission_planner.scenario import Cell, Scenario

__all__ = ["Shooter"]


class Shooter:
    """The lethal-mode shooter of one vehicle (never fires when not lethal)."""

    def __init__(self, scenario: Scenario, sysid: int, seed: int, lethal: bool = False) -> None:
        self.danger = truth_danger(scenario) if lethal else None
        self._shots = random.Random(f"sitl-lethal:{seed}:{sysid}")

    def shot_down(self, cell: Cell) -> bool:
        if self.danger is None:
            return False
        p = float(self.danger[cell[1], cell[0]])
        return self._shots.random() < p

