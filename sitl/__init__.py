"""Simulated PX4-style vehicles speaking MAVLink 2 over UDP.

`Fleet` runs one vehicle per UAV of a scenario in one process; see docs/sitl.md.
"""
