"""Simulated PX4-style vehicles speaking MAVLink 2 over UDP (issue 4, items 5-8).

`Fleet` runs one vehicle per UAV of a scenario in one process; see docs/sitl.md.
"""
