"""The mission loop: one planning agent per UAV, sharing observations over MAVLink."""
