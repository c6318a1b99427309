"""Fault-injecting middles for the bench tests, loopback only: a cuttable UDP relay on the MAVLink path and a
pty-to-pty relay on the radar's serial line that damages, drops, stalls and unplugs it, keeping a record of
exactly what it did to every frame (the oracle the receiver's counters are checked against).

- `CuttableRelay`: UDP between the bench's udpin port and the vehicle, both directions dropped while `up` is
  False (a radio link that drops); a `watch` callback sees every message from the vehicle (parsed even while
  cut) and may cut or restore the link, e.g. on the vehicle's own clock.
- `PtyFaultRelay`: between the radar's end of a serial line (any fd that reads and writes its byte stream: the
  slave of the pty a RadarDevice or the twin's virtual radar holds) and a pty of its own for the host, opened
  by the host through a symlink (`path`, as udev's /dev/serial/by-id names are) that is re-pointed when the
  relay "unplugs" the adapter. A script of (A-scan index, action, argument) steps run by the relay thread
  turns random frame faults on and off, stalls the line, and unplugs and replugs the port.
"""

from __future__ import annotations

import errno
import logging
import os
import select
import socket
import threading
import time
import tty
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

logger = logging.getLogger(__name__)

SYNC = b"\xA5\x5AGR"
HEADER_SIZE, TRAILER_SIZE = 20, 4
ASCAN = 0x01


class CuttableRelay:
    """A UDP relay on 127.0.0.1 between the bench (udpin port) and the vehicle, like a radio link that can drop.

    Vehicle -> relay -> bench and bench -> relay -> vehicle while up; both directions dropped while cut. It reads
    the vehicle's ATTITUDE time_boot_ms even while cut (what the vehicle's clock says at the moment), and hands
    every message from the vehicle to `watch` (before deciding whether its datagram goes through)."""

    def __init__(self, bench_port: int, vehicle_port: int | None = None, *,
                 watch: Callable[[Any], None] | None = None) -> None:
        """Bind a free port (self.port: where the vehicle streams to); vehicle_port None: the vehicle is
        whoever sends from another address than the bench (learned from its first datagram)."""
        self.bench = ("127.0.0.1", bench_port)
        self.vehicle = None if vehicle_port is None else ("127.0.0.1", vehicle_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.up = True
        self.watch = watch
        self.vehicle_boot_ms: int | None = None
        self.dropped = 0
        self.forwarded = 0
        self._mav = mavlink2.MAVLink(None)
        self._mav.robust_parsing = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="relay", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([self.sock], [], [], 0.05)
            if not r:
                continue
            try:
                data, addr = self.sock.recvfrom(65535)
            except OSError:
                continue
            from_vehicle = addr != self.bench if self.vehicle is None else addr == self.vehicle
            if from_vehicle:
                self.vehicle = addr
                for m in self._mav.parse_buffer(data) or []:
                    if m.get_type() == "ATTITUDE":
                        self.vehicle_boot_ms = m.time_boot_ms
                    if self.watch is not None:
                        self.watch(m)
            elif self.vehicle is None:  # nobody to send the bench's messages to yet
                continue
            if not self.up:
                self.dropped += 1
                continue
            try:
                self.sock.sendto(data, self.bench if from_vehicle else self.vehicle)
                self.forwarded += 1
            except OSError:
                pass

    def close(self) -> None:
        """Stop the thread and close the socket."""
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


# ----- the radar line -------------------------------------------------------------------------------------------
FAULT_KINDS = ("garbage", "false_sync", "flip_sync", "flip_header", "flip_body", "truncate", "truncate_header",
               "drop_bytes", "drop")


@dataclass
class FrameRecord:
    """What the relay did with one frame from the radar: outcome intact / damaged / dropped, the fault (or the
    line state that dropped it), bytes written to the host for it (garbage before it included), and the bytes
    of garbage written before it."""

    seq: int
    msg_type: int
    outcome: str
    fault: str
    written: int
    prefix: int = 0


@dataclass
class LineOracle:
    """The host parser's counters implied by the relay's records (hil/PROTOCOL.md, Receiving)."""

    frames_ok: int
    ascans_intact: list[int]  # sequence numbers of the A-scans that went through intact, in order
    crc_errors: int
    header_crc_errors: int
    seq_gaps: int
    frames_missing: int
    seq_repeats: int  # sequence number repeated or went backwards (a radar that restarted)
    resyncs: int
    bytes_in: int
    bytes_discarded: int
    faults: dict[str, int] = field(default_factory=dict)


def line_oracle(records: Sequence[FrameRecord]) -> LineOracle:
    """Counters a StreamParser fed the relay's output must show (with no partial frame abandoned)."""
    intact = [r for r in records if r.outcome == "intact"]
    seqs = np.array([r.seq for r in intact], dtype=np.int64)
    # the protocol's rule: d = (s - expected) mod 2^32, 0 < d < 2^31 a gap of d frames, else a repeat / restart
    d = (seqs[1:] - seqs[:-1] - 1) % (1 << 32)
    gaps = (d > 0) & (d < 1 << 31)
    crc = sum(r.fault in ("flip_body", "truncate", "drop_bytes") for r in records)
    hcrc = sum(r.fault in ("flip_header", "truncate_header", "false_sync") for r in records)
    resyncs, lost = 0, False
    for r in records:
        lost = lost or r.prefix > 0 or r.outcome == "damaged"
        if r.outcome == "intact":
            resyncs += lost
            lost = False
    faults: dict[str, int] = {}
    for r in records:
        if r.outcome != "intact" or r.prefix:
            faults[r.fault] = faults.get(r.fault, 0) + 1
    written = sum(r.written for r in records)
    in_frames = sum(r.written - r.prefix for r in intact)
    return LineOracle(frames_ok=len(intact), ascans_intact=[r.seq for r in intact if r.msg_type == ASCAN],
                      crc_errors=crc, header_crc_errors=hcrc, seq_gaps=int(gaps.sum()),
                      frames_missing=int(d[gaps].sum()), seq_repeats=int(np.sum((d > 0) & ~gaps)),
                      resyncs=resyncs, bytes_in=written, bytes_discarded=written - in_frames, faults=faults)


def _raw_fd(path: str) -> int:
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    return fd


class PtyFaultRelay:
    """The radar's byte stream (upstream fd) relayed to a pty of its own, the host opening `path`; faults by
    script. Host -> radar bytes go through untouched (the host's control messages), radar -> host whole frames
    at a time: intact, damaged, or dropped (FrameRecord per frame, in `records`).

    Script steps (A-scan index, action, argument), run when that many A-scans have come from the radar:
    ("faults", rate): from here each A-scan is faulted with probability `rate` (one of `kinds`, at random;
    replies and reports always go through); ("stall", s): nothing reaches the host for s [s wall] (a radar that
    went silent; what it sends meanwhile is dropped); ("unplug", s): the adapter goes away: after a 0.3 s quiet
    drain the host's pty is closed (its reads fail) and `path` removed, s [s wall] later a new pty appears at
    `path`, and frames reach the host again once it has written something there (a reopened port sends a
    request; until then a pty may still echo or flush). Steps wait for `quiet` intact A-scans after the last
    fault, so that no damaged frame is left waiting for bytes across a silence."""

    def __init__(self, upstream_fd: int, path: Path, *, script: Sequence[tuple[int, str, float]] = (),
                 seed: int = 0, kinds: Sequence[str] = FAULT_KINDS, quiet: int = 12,
                 write_timeout: float = 5.0) -> None:
        """upstream_fd: the radar's side (kept open; the caller closes it); path: the symlink to create."""
        self.up_fd = upstream_fd
        self.path = Path(path)
        self.script = sorted(script, key=lambda s: s[0])
        self.rng = np.random.default_rng(seed)
        self.kinds = tuple(kinds)
        self.quiet = int(quiet)
        self.write_timeout = float(write_timeout)
        self.records: list[FrameRecord] = []
        self.ascans = 0  # A-scans received from the radar
        self.rate = 0.0
        self.state = "up"  # up, stall, drain, down, await_host
        self.unplugs = 0
        self.events: list[tuple[float, str]] = []  # (monotonic time, what happened)
        self.error: BaseException | None = None
        self.script_done = threading.Event()
        self._since_fault = 10 ** 9
        self._until = 0.0
        self._down_s = 0.0
        self._buf = bytearray()
        self._master: int | None = None
        self._slave: int | None = None
        self._lock = threading.Lock()
        self._make_port()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pty-fault-relay", daemon=True)
        self._thread.start()
        if not self.script:
            self.script_done.set()

    # ----- the host's port
    def _make_port(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # raw before the host opens it: no echo, no line editing
        self._master, self._slave = master, slave
        tmp = self.path.with_name(self.path.name + ".new")
        tmp.unlink(missing_ok=True)
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, self.path)

    def _drop_port(self) -> None:
        self.path.unlink(missing_ok=True)
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None

    # ----- frames from the radar
    def _record(self, frame: bytes, outcome: str, fault: str, written: int, prefix: int = 0) -> None:
        seq = int.from_bytes(frame[8:12], "little")
        self.records.append(FrameRecord(seq, frame[5], outcome, fault, written, prefix))

    def _write(self, data: bytes) -> None:
        """Write all of `data` to the host's pty (within write_timeout, else raise)."""
        deadline = time.monotonic() + self.write_timeout
        view = memoryview(data)
        while view:
            _, w, _ = select.select([], [self._master], [], max(0.0, deadline - time.monotonic()))
            if not w:
                raise TimeoutError(f"the host stopped reading: {len(view)} B not written")
            n = os.write(self._master, view)
            view = view[n:]

    def _garbage(self, n: int) -> bytes:
        g = self.rng.integers(0, 255, n, dtype=np.uint8)  # 0..254 shifted past 0xA5: never a sync word
        return (g + (g >= 0xA5)).astype(np.uint8).tobytes()

    def _fault(self, frame: bytes) -> None:
        kind = self.kinds[int(self.rng.integers(len(self.kinds)))]
        n = len(frame)
        prefix = b""
        out = frame
        outcome = "damaged"
        if kind == "garbage":
            prefix, outcome = self._garbage(int(self.rng.integers(1, 300))), "intact"
        elif kind == "false_sync":
            prefix, outcome = SYNC + self._garbage(16), "intact"
        elif kind in ("flip_sync", "flip_header", "flip_body"):
            lo, hi = {"flip_sync": (0, 4), "flip_header": (4, HEADER_SIZE), "flip_body": (HEADER_SIZE, n)}[kind]
            b = bytearray(frame)
            b[int(self.rng.integers(lo, hi))] ^= 1 << int(self.rng.integers(8))
            out = bytes(b)
        elif kind == "truncate":
            out = frame[:int(self.rng.integers(HEADER_SIZE, n))]
        elif kind == "truncate_header":
            out = frame[:int(self.rng.integers(len(SYNC), HEADER_SIZE))]
        elif kind == "drop_bytes":
            a = int(self.rng.integers(HEADER_SIZE, n - 1))
            out = frame[:a] + frame[int(self.rng.integers(a + 1, n + 1)):]
        elif kind == "drop":
            out, outcome = b"", "dropped"
        self._write(prefix + out)
        self._record(frame, outcome, kind, len(prefix) + len(out), len(prefix))

    def _frame(self, frame: bytes) -> None:
        is_ascan = frame[5] == ASCAN
        if is_ascan:
            self.ascans += 1
            self._run_script()
        if self.state != "up":
            self._record(frame, "dropped", self.state, 0)
            return
        if is_ascan and self.rate > 0 and self.rng.random() < self.rate:
            self._since_fault = 0
            self._fault(frame)
            return
        self._write(frame)
        self._record(frame, "intact", "none", len(frame))
        self._since_fault += is_ascan

    def _run_script(self) -> None:
        while self.script and self.ascans >= self.script[0][0] and self.state == "up":
            _, action, arg = self.script[0]
            if action != "faults" and self._since_fault < self.quiet:
                return  # a damaged frame may still wait for bytes: let intact ones follow first
            self.script.pop(0)
            self.events.append((time.monotonic(), f"{action} {arg:g} at A-scan {self.ascans}"))
            logger.info("relay: %s %g at A-scan %d", action, arg, self.ascans)
            if action == "faults":
                self.rate = float(arg)
            elif action == "stall":
                self.state, self._until = "stall", time.monotonic() + float(arg)
            elif action == "unplug":
                self.state, self._until, self._down_s = "drain", time.monotonic() + 0.3, float(arg)
            else:
                raise ValueError(f"unknown relay action {action!r}")

    def _split(self) -> None:
        buf = self._buf
        while len(buf) >= HEADER_SIZE:
            if buf[:4] != SYNC:  # the radar's own output is clean; say so if not, and find the next frame
                i = buf.find(SYNC, 1)
                logger.error("relay: %d bytes before a sync word from the radar", i if i > 0 else len(buf))
                del buf[:i if i > 0 else len(buf)]
                continue
            total = HEADER_SIZE + int.from_bytes(buf[12:16], "little") + TRAILER_SIZE
            if len(buf) < total:
                return
            frame = bytes(buf[:total])
            del buf[:total]
            self._frame(frame)

    # ----- line states over time
    def _tick(self) -> None:
        now = time.monotonic()
        if self.state == "stall" and now >= self._until:
            self.state = "up"
            self.events.append((now, "stall over"))
        elif self.state == "drain" and now >= self._until:
            self._drop_port()
            self.state, self._until = "down", now + self._down_s
            self.unplugs += 1
            self.events.append((now, "unplugged"))
        elif self.state == "down" and now >= self._until:
            self._make_port()
            self.state = "await_host"
            self.events.append((now, "plugged in again"))
        if not self.script and self.state == "up":
            self.script_done.set()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                fds = [self.up_fd] + ([self._master] if self._master is not None else [])
                r, _, _ = select.select(fds, [], [], 0.02)
                if self.up_fd in r:
                    try:
                        data = os.read(self.up_fd, 1 << 16)
                    except OSError as e:
                        if e.errno != errno.EIO:  # EIO: the radar's side closed
                            raise
                        data = b""
                    if not data:
                        time.sleep(0.02)
                    self._buf += data
                    self._split()
                if self._master is not None and self._master in r:
                    try:
                        data = os.read(self._master, 4096)
                    except OSError as e:
                        if e.errno != errno.EIO:  # EIO: the host closed its end for now
                            raise
                        data = b""
                    if data:
                        if self.state == "await_host":
                            self.state = "up"
                            self.events.append((time.monotonic(), "host back"))
                        os.write(self.up_fd, data)
                    else:
                        time.sleep(0.01)
                self._tick()
        except BaseException as e:  # noqa: BLE001 - reported to the test
            self.error = e
            logger.exception("fault relay failed")

    def oracle(self) -> LineOracle:
        """The host parser's counters implied by the records so far."""
        return line_oracle(self.records)

    def close(self) -> None:
        """Stop the thread, close the host's pty and remove `path` (the upstream fd stays the caller's)."""
        self._stop.set()
        self._thread.join(2.0)
        self._drop_port()


def open_raw(path: str) -> int:
    """Open a tty by path read-write, raw (what the relay takes as the radar's side of a pty the radar holds)."""
    return _raw_fd(path)
