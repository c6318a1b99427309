"""Device side of the radar link: answers control messages and streams A-scans at the configured cadence.

`RadarDevice(link, source)` is what a radar (or the twin's virtual radar) runs behind its serial port. Its clock
is the radar's free-running microsecond clock, `speedup` times wall-clock time. While streaming, step k of the
switching cycle is triggered at start + k * step period (radar clock) and its channels are sent as one A-scan
frame each, with the samples `source(StepRequest)` returns. A device that falls more than `max_lag_cycles`
behind (the link cannot keep up) skips the late steps and counts their frames as dropped, and a frame whose
write times out (the host stopped reading) is dropped too; with an infinite `speedup` it free-runs as fast as
the link takes frames.

Amplitude scale: a source that returns samples already in the wire format sends them with the device's
`amplitude_scale` (its calibration, default 1); a source that returns floating-point physical values for an
integer wire format gets them quantized per A-scan (`frame_format.quantize`: full range, scale in the frame),
as a vendor bridge with block scaling would. Every frame carries the configured sample kind.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hil.radar.frame_format import (SEQ_MODULUS, Ack, AScanFrame, Configure, DeviceState, MalformedMessage,
                                    Message, MsgType, Nak, Reason, Start, StatusReport, StatusRequest, Stop,
                                    UnknownMessage, as_float32, quantize)
from hil.radar.link_budget import LinkBudgetError, check_link_budget
from hil.radar.serial_link import LinkWriteTimeout, SerialLink
from hil.radar.settings import RadarSettings, SampleFormat

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class StepRequest:
    """One acquisition step to fill: cycle counter, step index, radar trigger time [us] and its channels."""

    cycle: int
    step: int
    timestamp_us: int  # radar clock at the step's trigger [us]
    channels: tuple[tuple[int, int], ...]  # (tx, rx), 0-based, one A-scan each
    settings: RadarSettings


# one [n_samples] array per channel of the step: wire-format samples, or floating-point physical values
FrameSource = Callable[[StepRequest], Sequence[np.ndarray]]


def ramp_pattern(req: StepRequest, tx: int, rx: int) -> np.ndarray:
    """Deterministic samples of one channel (a ramp offset by cycle, step and channel), in the wire dtype."""
    n = req.settings.n_samples
    base = 7 * req.cycle + 131 * req.step + 17 * tx + 3 * rx
    values = (np.arange(n, dtype=np.int64) + base) % 30_000 - 15_000
    return values.astype(req.settings.sample_format.dtype)


def ramp_source(req: StepRequest) -> list[np.ndarray]:
    """Frame source of `ramp_pattern` arrays (what the link tests check sample by sample)."""
    return [ramp_pattern(req, tx, rx) for tx, rx in req.channels]


@dataclass
class DeviceCounters:
    """What the device did (cumulative)."""

    cycles: int = 0  # switching cycles completed
    frames_sent: int = 0  # A-scan frames sent
    frames_dropped: int = 0  # A-scans skipped: the device fell behind, or a write timed out
    control_received: int = 0  # control messages handled
    naks_sent: int = 0


class RadarDevice:
    """Radar-side responder and streamer on one SerialLink; `start()` runs it in a thread, `close()` stops it."""

    def __init__(self, link: SerialLink, source: FrameSource = ramp_source,
                 settings: RadarSettings | None = None, *, speedup: float = 1.0, max_lag_cycles: float = 1.0,
                 clock: Callable[[], float] = time.monotonic, check_baud: bool = True,
                 accept: Callable[[RadarSettings], Reason] | None = None, amplitude_scale: float = 1.0,
                 epoch: float | None = None) -> None:
        """clock [s]: the time base the radar clock runs on (speedup x faster); epoch [s]: the clock reading at
        which the radar clock reads 0 (None: when the device is created; 0 makes radar time = clock x speedup,
        how the twin's virtual radar ties it to the simulation clock); amplitude_scale: physical value of one
        wire-format sample unit (sources returning integers)."""
        if not speedup > 0:
            raise ValueError(f"speedup {speedup} must be > 0")
        if not (math.isfinite(as_float32(amplitude_scale)) and as_float32(amplitude_scale) > 0):
            raise ValueError(f"amplitude_scale {amplitude_scale} must be a finite float32 > 0")
        self.link = link
        self.source = source
        self.settings = settings or RadarSettings()
        self.speedup = float(speedup)
        self.max_lag_cycles = float(max_lag_cycles)
        self.clock = clock
        self.check_baud = check_baud
        self.accept = accept  # what this radar can do: Reason.OK, or why not (BAD_PARAMETER, UNSUPPORTED_FORMAT)
        self.amplitude_scale = as_float32(amplitude_scale)  # physical value of one wire-format sample unit
        self.state = DeviceState.IDLE
        self.counters = DeviceCounters()
        self._wall0 = clock() if epoch is None else float(epoch)
        self._free_us = 0  # radar clock of a free-running (infinite speedup) device [us]
        self._next_step_us = 0.0  # radar time of the next trigger [us]
        self._step = 0
        self._cycle = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    # --- radar clock -------------------------------------------------------------------------------------------
    @property
    def free_running(self) -> bool:
        """True when speedup is infinite: frames as fast as the link takes them."""
        return math.isinf(self.speedup)

    def radar_time_us(self) -> int:
        """The radar's free-running clock now [us]."""
        if self.free_running:
            return self._free_us
        return int((self.clock() - self._wall0) * self.speedup * 1e6)

    def _wall_until(self, radar_us: float) -> float:
        """Wall-clock seconds until the radar clock reads `radar_us` [s]."""
        if self.free_running:
            return 0.0
        return max(0.0, (radar_us - self.radar_time_us()) / (self.speedup * 1e6))

    # --- control -----------------------------------------------------------------------------------------------
    def handle(self, msg: Message) -> None:
        """Answer one message from the host (ACK / NAK, STATUS_REPORT) and apply it."""
        if isinstance(msg, (Start, Stop, Configure, StatusRequest)):
            self.counters.control_received += 1
        if isinstance(msg, Start):
            if self.state != DeviceState.STREAMING:
                self._begin_streaming()
            self._ack(msg, MsgType.START)
        elif isinstance(msg, Stop):
            if self.state == DeviceState.STREAMING:
                logger.info("radar stopped at cycle %d step %d", self._cycle, self._step)
            self.state = DeviceState.IDLE
            self._ack(msg, MsgType.STOP)
        elif isinstance(msg, Configure):
            self._configure(msg)
        elif isinstance(msg, StatusRequest):
            self._ack(msg, MsgType.STATUS_REQUEST)
            self.link.send(self.status_report(msg.seq))
        elif isinstance(msg, UnknownMessage):
            self._nak(msg.seq, msg.msg_type, Reason.UNKNOWN_TYPE)
        elif isinstance(msg, MalformedMessage):
            self._nak(msg.seq, msg.msg_type, Reason.MALFORMED)
        else:
            logger.debug("ignoring %s from the host (device-to-host type)", type(msg).__name__)

    def _configure(self, msg: Configure) -> None:
        if self.state == DeviceState.STREAMING:
            self._nak(msg.seq, MsgType.CONFIGURE, Reason.BUSY)
            return
        if self.check_baud:
            try:
                check_link_budget(msg.settings, self.link.baud)
            except LinkBudgetError as e:
                logger.warning("refusing configuration: %s", e)
                self._nak(msg.seq, MsgType.CONFIGURE, Reason.LINK_TOO_SLOW)
                return
        if self.accept is not None:
            reason = Reason(self.accept(msg.settings))
            if reason != Reason.OK:
                self._nak(msg.seq, MsgType.CONFIGURE, reason)
                return
        self.settings = msg.settings
        logger.info("configured: %d channels x %d %s %s, cycle %d us", len(msg.settings.channels),
                    msg.settings.n_samples, msg.settings.sample_format.name, msg.settings.sample_kind.name,
                    msg.settings.cycle_period_us)
        self._ack(msg, MsgType.CONFIGURE)

    def _ack(self, msg: Message, msg_type: MsgType) -> None:
        self.link.send(Ack(msg.seq, int(msg_type)))

    def _nak(self, seq: int, msg_type: int, reason: Reason) -> None:
        self.counters.naks_sent += 1
        self.link.send(Nak(seq, int(msg_type), int(reason)))

    def status_report(self, request_seq: int) -> StatusReport:
        """The device's STATUS_REPORT answering `request_seq`."""
        c = self.counters
        rx_errors = (self.link.parser.counters.crc_errors + self.link.parser.counters.malformed
                     + self.link.parser.counters.unknown_type)
        return StatusReport(request_seq, self.state, self.radar_time_us(), c.cycles, c.frames_sent,
                            c.frames_dropped, rx_errors, self.settings)

    # --- streaming ---------------------------------------------------------------------------------------------
    def _begin_streaming(self) -> None:
        self.state = DeviceState.STREAMING
        if self._step:  # a cycle cut short by STOP: the next one gets a new number
            self._cycle = (self._cycle + 1) % SEQ_MODULUS
        self._step = 0
        self._next_step_us = float(self.radar_time_us())
        logger.info("radar streaming: cycle %d, %d steps of %.0f us", self._cycle, self.settings.n_steps,
                    self.settings.step_period_us)

    def _advance_step(self) -> None:
        self._step += 1
        self._next_step_us += self.settings.step_period_us
        if self._step == self.settings.n_steps:
            self._step = 0
            self._cycle = (self._cycle + 1) % SEQ_MODULUS
            self.counters.cycles += 1

    def _send_due_steps(self) -> None:
        s = self.settings
        if not self.free_running:
            lag = self.radar_time_us() - self._next_step_us
            max_lag = self.max_lag_cycles * s.cycle_period_us
            while lag > max_lag:  # the link could not keep up: skip steps, as a radar with a full buffer would
                self.counters.frames_dropped += s.channels_per_step
                self._advance_step()
                lag -= s.step_period_us
        while self.state == DeviceState.STREAMING and self._wall_until(self._next_step_us) <= 0.0:
            ts = int(round(self._next_step_us))
            req = StepRequest(self._cycle, self._step, ts, s.step_channels(self._step), s)
            arrays = self.source(req)
            if len(arrays) != len(req.channels):
                raise ValueError(f"frame source returned {len(arrays)} arrays for {len(req.channels)} channels")
            for (tx, rx), samples in zip(req.channels, arrays):
                samples = np.asarray(samples)
                if samples.shape != (s.n_samples,):
                    raise ValueError(f"frame source returned shape {samples.shape}, expected ({s.n_samples},)")
                if samples.dtype.kind == "f" and s.sample_format != SampleFormat.FLOAT32:
                    wire, scale = quantize(samples, s.sample_format)  # physical values: block-scaled per A-scan
                else:
                    wire, scale = samples.astype(s.sample_format.dtype, copy=False), self.amplitude_scale
                frame = AScanFrame(ts, self._cycle, self._step, s.n_steps, tx, rx, wire, s.sample_interval_ps,
                                   s.time_zero_ps, sample_kind=s.sample_kind, amplitude_scale=scale)
                try:
                    self.link.send(frame)
                    self.counters.frames_sent += 1
                except LinkWriteTimeout as e:  # the host stopped reading: drop, as a radar with a full FIFO
                    self.counters.frames_dropped += 1
                    logger.warning("A-scan dropped: %s", e)
            self._advance_step()
            if self.free_running:
                self._free_us = int(round(self._next_step_us))
                return  # one step per loop turn: control messages keep being answered
            for msg in self.link.receive(0.0):  # behind schedule: still answer the host between steps
                self.handle(msg)

    def run_once(self, max_wait: float = 0.05) -> None:
        """Send the steps that are due, then wait up to `max_wait` [s] (less if a step falls due) for the host."""
        if self.state == DeviceState.STREAMING:
            self._send_due_steps()
            wait = min(max_wait, self._wall_until(self._next_step_us))
        else:
            wait = max_wait
        for msg in self.link.receive(wait):
            self.handle(msg)

    def serve(self) -> None:
        """Run until close() (the thread's body); a link or source failure sets FAULT and ends it."""
        try:
            while not self._stop.is_set():
                self.run_once()
        except Exception as e:  # noqa: BLE001 - a failing source or port ends the device, never silently
            if not self._stop.is_set():
                self.error = e
                self.state = DeviceState.FAULT
                logger.exception("radar device stopped: %s", e)

    def start(self) -> RadarDevice:
        """Serve in a daemon thread; returns self."""
        self._thread = threading.Thread(target=self.serve, name="radar-device", daemon=True)
        self._thread.start()
        return self

    def close(self, timeout: float = 2.0) -> None:
        """Stop the thread (waits at most `timeout` [s]) and close the link."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                logger.warning("radar device thread still running after %.1f s", timeout)
        self.link.close()
