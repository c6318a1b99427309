"""One end of the radar serial link over pyserial: framed send, bounded-time receive through the stream parser.

`SerialLink(port)` takes a device path or pyserial URL (`/dev/ttyUSB0`, `/dev/pts/3`, `loop://`, `rfc2217://...`,
opened with `serial.serial_for_url`), an already-open file descriptor (e.g. a pty master, wrapped by `FdSerial`,
a pyserial port on that fd) or a pyserial port object. Reads use a short fixed pyserial timeout and every
`receive` returns by its deadline; a partial frame with no byte for `frame_timeout` seconds is abandoned.
Both the host (`RadarClient`) and the device side (`RadarDevice`) use it. A port that failed (a USB-serial
adapter unplugged or reset: reads and writes raise LinkError) can be opened again by the same name with
`reopen()`; the stream parser and the counters carry on across it (the frames lost meanwhile show as a
sequence gap).
"""

from __future__ import annotations

import errno
import fcntl
import logging
import os
import threading
import time
from dataclasses import asdict, dataclass

import serial

from hil.radar.frame_format import SEQ_MODULUS, Message, encode
from hil.radar.link_budget import DEFAULT_BAUD
from hil.radar.stream_parser import DEFAULT_MAX_BODY, StreamParser

logger = logging.getLogger(__name__)

POLL_INTERVAL = 0.005  # pyserial read timeout: the granularity of every wait [s]


class LinkError(RuntimeError):
    """The serial port failed (closed, unplugged, write timed out)."""


class LinkWriteTimeout(LinkError):
    """A write did not complete within the write timeout (the far end is not reading); part may have gone out."""


class FdSerial(serial.Serial):
    """A pyserial port on an open file descriptor (duplicated, so closing the port leaves `fd` open)."""

    def __init__(self, fd: int, **kwargs) -> None:
        self._source_fd = int(fd)
        super().__init__(port=f"fd:{fd}", **kwargs)

    def open(self) -> None:
        """Open: as serialposix.Serial.open, on a duplicate of the descriptor instead of a path."""
        if self.is_open:
            raise serial.SerialException("Port is already open.")
        self.fd = os.dup(self._source_fd)
        os.set_blocking(self.fd, False)
        self.pipe_abort_read_r, self.pipe_abort_read_w = None, None
        self.pipe_abort_write_r, self.pipe_abort_write_w = None, None
        try:
            self._reconfigure_port(force_update=True)
            try:
                if not self._dsrdtr:
                    self._update_dtr_state()
                if not self._rtscts:
                    self._update_rts_state()
            except OSError as e:  # a pty has no modem lines
                if e.errno not in (errno.EINVAL, errno.ENOTTY):
                    raise
            self.pipe_abort_read_r, self.pipe_abort_read_w = os.pipe()
            self.pipe_abort_write_r, self.pipe_abort_write_w = os.pipe()
            fcntl.fcntl(self.pipe_abort_read_r, fcntl.F_SETFL, os.O_NONBLOCK)
            fcntl.fcntl(self.pipe_abort_write_r, fcntl.F_SETFL, os.O_NONBLOCK)
        except BaseException:
            os.close(self.fd)
            self.fd = None
            for name in ("pipe_abort_read_r", "pipe_abort_read_w", "pipe_abort_write_r", "pipe_abort_write_w"):
                if getattr(self, name) is not None:
                    os.close(getattr(self, name))
                    setattr(self, name, None)
            raise
        self.is_open = True


def open_port(port: str | int | serial.SerialBase, baud: int = DEFAULT_BAUD,
              write_timeout: float = 1.0) -> serial.SerialBase:
    """A pyserial port for a path / URL, an open fd or an existing port; `baud` [bit/s], write timeout [s]."""
    if isinstance(port, serial.SerialBase):
        return port
    if isinstance(port, int):
        return FdSerial(port, baudrate=baud, timeout=POLL_INTERVAL, write_timeout=write_timeout)
    return serial.serial_for_url(port, baudrate=baud, timeout=POLL_INTERVAL, write_timeout=write_timeout)


@dataclass
class LinkCounters:
    """Traffic of one link end (cumulative)."""

    frames_sent: int = 0
    bytes_sent: int = 0  # [B]
    bytes_received: int = 0  # [B]
    partial_timeouts: int = 0  # partial frames abandoned: no byte for frame_timeout
    reopens: int = 0  # successful reopen() calls (port closed and opened again)
    reopen_failures: int = 0  # reopen() calls that could not open the port (not there yet)

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict."""
        return asdict(self)


class SerialLink:
    """Framed messages over one serial port: `send(msg)`, `receive(timeout)`; own u32 sequence counter."""

    def __init__(self, port: str | int | serial.SerialBase, baud: int = DEFAULT_BAUD, *,
                 frame_timeout: float = 0.2, write_timeout: float = 1.0, max_body: int = DEFAULT_MAX_BODY,
                 seq_bits: int = 32, first_seq: int = 0) -> None:
        self._spec = port  # what reopen() opens again
        self._write_timeout = float(write_timeout)
        self.port = open_port(port, baud, write_timeout)
        self._bound_timeout()
        self.frame_timeout = float(frame_timeout)
        self.parser = StreamParser(max_body=max_body, seq_bits=seq_bits)
        self.counters = LinkCounters()
        self._seq = int(first_seq) % SEQ_MODULUS
        self._last_rx = time.monotonic()
        self._write_lock = threading.Lock()

    def _bound_timeout(self) -> None:
        if self.port.timeout is None or self.port.timeout > POLL_INTERVAL:
            self.port.timeout = POLL_INTERVAL  # never block longer than one poll interval

    @property
    def baud(self) -> int:
        """The port's baud rate [bit/s] (a pty ignores it; the link budget still uses it)."""
        return int(self.port.baudrate)

    def next_seq(self) -> int:
        """Take the next sequence number of this end (u32, wraps)."""
        seq = self._seq
        self._seq = (self._seq + 1) % SEQ_MODULUS
        return seq

    def send(self, msg: Message, seq: int | None = None) -> int:
        """Encode and write `msg` (with `seq`, else the next sequence number); return the sequence number used."""
        seq = self.next_seq() if seq is None else seq
        self.send_raw(encode(msg, seq))
        return seq

    def send_raw(self, data: bytes) -> None:
        """Write `data` whole within the write timeout, or raise LinkWriteTimeout (LinkError if the port fails)."""
        with self._write_lock:
            try:
                self.port.write(data)
            except serial.SerialTimeoutException as e:
                raise LinkWriteTimeout(f"write of {len(data)} B timed out after {self.port.write_timeout} s") from e
            except (serial.SerialException, OSError) as e:
                raise LinkError(f"write failed: {e}") from e
        self.counters.frames_sent += 1
        self.counters.bytes_sent += len(data)

    def _read_available(self, block: bool) -> bytes:
        try:
            waiting = self.port.in_waiting
            if not waiting and not block:
                return b""
            data = self.port.read(waiting or 1)  # waits at most POLL_INTERVAL for the first byte
            if len(data) == 1 and not waiting:
                more = self.port.in_waiting
                if more:
                    data += self.port.read(more)
        except (serial.SerialException, OSError) as e:
            raise LinkError(f"read failed: {e}") from e
        return data

    def receive(self, timeout: float) -> list[Message]:
        """Messages that arrive within `timeout` [s]: returns as soon as one is complete, [] at the deadline.

        `timeout` 0 only takes the bytes already waiting (never blocks).
        """
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            data = self._read_available(block=timeout > 0)
            now = time.monotonic()
            if data:
                self._last_rx = now
                self.counters.bytes_received += len(data)
                msgs = self.parser.feed(data)
            elif self.parser.pending and now - self._last_rx > self.frame_timeout:
                self.counters.partial_timeouts += 1
                logger.debug("abandoning %d pending bytes after %.3f s without data", self.parser.pending,
                             now - self._last_rx)
                msgs = self.parser.expire()
            else:
                msgs = []
            if msgs or now >= deadline:
                return msgs

    def reopen(self) -> None:
        """Close the port and open it again by the name (or fd, or port object) it was opened with, at the same
        baud rate; raise LinkError if it cannot be opened (yet). The parser keeps its state and counters: a
        partial frame from before is abandoned after frame_timeout as usual, lost frames count as a gap."""
        baud = self.baud
        self.close()
        try:
            if isinstance(self._spec, serial.SerialBase):
                self._spec.open()
                port = self._spec
            else:
                port = open_port(self._spec, baud, self._write_timeout)
        except (serial.SerialException, OSError, ValueError) as e:
            self.counters.reopen_failures += 1
            raise LinkError(f"reopen of {self._spec!r} failed: {e}") from e
        with self._write_lock:
            self.port = port
        self._bound_timeout()
        self._last_rx = time.monotonic()
        self.counters.reopens += 1
        logger.info("serial port %r reopened", self._spec)

    def close(self) -> None:
        """Close the port."""
        try:
            self.port.close()
        except (serial.SerialException, OSError) as e:
            logger.debug("closing the port: %s", e)

    def __enter__(self) -> SerialLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
