"""Bench geo-referencing: radar clock -> vehicle clock, the pose from telemetry, TX/RX phase centres per frame."""
