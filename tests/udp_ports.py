"""Free loopback UDP ports for the bench tests (127.0.0.1 only): the bench's own helper."""

from __future__ import annotations

from hil.mavlink.connection import free_udp_port

__all__ = ["free_udp_port"]
