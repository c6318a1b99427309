"""Ground-station (bench) MAVLink side: link, mission upload, pre-flight checks, telemetry, signing.

Imports gprsar and hil.frames only (never sim or scenarios). Everything speaks MAVLink 2 (common dialect).
"""
