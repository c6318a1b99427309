"""The twin's stand-ins at the bench: a PX4-like MAVLink 2 vehicle on the flight core, ArduPilot SITL JSON physics."""
