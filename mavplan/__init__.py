"""The mavplan command line: wires the planner, the bridge and the SITL together."""

__version__ = "0.1.0"
