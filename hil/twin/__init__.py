"""The flight twin as a MAVLink 2 vehicle: a FlightCore in real time (or faster) following guidance, PX4-like."""
