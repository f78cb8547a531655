"""When an agent may acknowledge a lockstep step (docs/loop.md#lockstep): once it holds
every report the step counts, so that each agent plans from the same belief as the
in-process simulation. Socket-free: it says what to do, the agent does it.
"""

from __future__ import annotations

from dataclasses import dataclass

from mavlink_bridge import lockstep as ls

LOCKSTEP_LOSS_S = 0.1      # a lockstep step still short of reports after this: some were lost
FINISHED_WAIT_S = 2.0      # a finished agent does not wait longer than this for the last step


@dataclass(frozen=True)
class GateDecision:
    act: bool          # replan if needed, then acknowledge the step
    ask: bool = False  # reports seem lost: ask the swarm for what is missing


class StepGate:
    """The newest acknowledged step and how long the next one waits for reports."""

    def __init__(self) -> None:
        self.acked = -1
        self._wait_since: float | None = None

    def pending(self, step: ls.Step | None) -> bool:
        """A step not acknowledged yet."""
        return step is not None and step.step > self.acked

    def decide(self, step: ls.Step, held: int, finished: bool, now: float) -> GateDecision:
        """Whether the pending step can be acted on with held reports in the store.

        Parameters
        ----------
        step : Step
            The pending step.
        held : int
            Reports the agent holds.
        finished : bool
            Its vehicle is done, lost or failed (it waits at most FINISHED_WAIT_S).
        now : float
            Monotonic seconds.

        Returns
        -------
        GateDecision
        """
        if held >= step.total_reports:
            self._wait_since = None
            return GateDecision(act=True)
        if self._wait_since is None:
            self._wait_since = now
        waited = now - self._wait_since
        if finished and waited > FINISHED_WAIT_S:
            self._wait_since = None
            return GateDecision(act=True)
        return GateDecision(act=False, ask=waited > LOCKSTEP_LOSS_S)

    def acknowledged(self, step: ls.Step) -> None:
        self.acked = step.step


__all__ = ["FINISHED_WAIT_S", "LOCKSTEP_LOSS_S", "GateDecision", "StepGate"]
