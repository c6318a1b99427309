"""Bench side of the radar: serial frame protocol (hil/PROTOCOL.md), stream parser, link budget, both link ends.

Modules, one job each: `settings` (what the radar acquires), `frame_format` (byte layout, encode / decode),
`stream_parser` (frames out of arbitrary byte chunks, counters), `link_budget` (baud rate vs frame rate),
`serial_link` (pyserial port, bounded-time receive), `client` (host: control with ACK / retries, frames),
`device` (radar side: responder and paced streamer over a pluggable frame source), `doc_example` (the
PROTOCOL.md example frames), `measure` (throughput figures). Imports gprsar (array presets, radar defaults) only.
"""
