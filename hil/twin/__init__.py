"""Digital-twin stand-ins for the hardware-in-the-loop boundary (simulated autopilot links, radar)."""
