"""Host side of the radar link: control messages with ACK / NAK, timeouts and retries, and the A-scan stream.

Single-threaded: every call reads the link itself and returns by its deadline. A-scan frames that arrive while
waiting for an acknowledgement are queued and come out of `frames()` in order. A retry retransmits the same
bytes (same sequence number); every control message is idempotent, so the device simply answers again.

Reconnecting (`reconnect_interval` set): when the port fails under `frames()` (a USB-serial adapter unplugged or
reset: LinkError), the client closes it and tries to open it again by the same name every reconnect_interval
seconds, still returning by the frames() deadline (a caller looping on frames() keeps trying for as long as it
loops). Once open, it asks the radar for its STATUS_REPORT and, if it had started the stream and the radar is no
longer streaming (it was power-cycled too), configures it again (when its settings differ) and restarts it; the
radar itself normally kept streaming, and the frames lost meanwhile show as a sequence gap.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import asdict, dataclass

from hil.radar.frame_format import (Ack, AScanFrame, Configure, DeviceState, Message, MsgType, Nak, Reason,
                                    Start, StatusReport, StatusRequest, Stop, encode)
from hil.radar.link_budget import check_link_budget
from hil.radar.serial_link import LinkError, SerialLink
from hil.radar.settings import RadarSettings

logger = logging.getLogger(__name__)


class RadarTimeout(TimeoutError):
    """No acknowledgement (or status report) within the timeout after every retry."""


class RadarNak(RuntimeError):
    """The radar refused a control message."""

    def __init__(self, nak: Nak) -> None:
        try:
            why = Reason(nak.reason).name
        except ValueError:
            why = f"reason {nak.reason}"
        try:
            what = MsgType(nak.acked_type).name
        except ValueError:
            what = f"type 0x{nak.acked_type:02x}"
        super().__init__(f"radar refused {what} (seq {nak.acked_seq}): {why}")
        self.nak = nak


@dataclass
class ClientCounters:
    """Control-plane outcomes and stream timeouts (cumulative)."""

    requests: int = 0
    retries: int = 0  # retransmissions after an acknowledgement timeout
    ack_timeouts: int = 0  # requests that got no answer after every retry
    naks: int = 0
    frame_timeouts: int = 0  # frames() calls that ended because no frame came for idle_timeout
    frames_received: int = 0
    unsolicited: int = 0  # ACK / NAK / STATUS_REPORT answering nothing pending
    link_errors: int = 0  # port failures (LinkError) seen by frames() with reconnecting on
    reconnects: int = 0  # the port opened again after a failure
    restores: int = 0  # radar state checked after a reconnect (STATUS_REPORT answered)
    restarts: int = 0  # of those, the stream restarted (the radar was no longer streaming)
    restore_failures: int = 0  # state checks after a reconnect that failed (retried on the next frames() turn)

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict."""
        return asdict(self)


class RadarClient:
    """Bench end of the radar link: configure / start / stop / status, then iterate A-scan frames."""

    def __init__(self, link: SerialLink, *, ack_timeout: float = 0.5, retries: int = 3,
                 check_baud: bool = True, reconnect_interval: float | None = None) -> None:
        """ack_timeout [s] per try, retries after the first; reconnect_interval [s]: with it, frames() survives a
        port failure by reopening the port that often (module docstring); None: LinkError propagates."""
        self.link = link
        self.ack_timeout = float(ack_timeout)
        self.retries = int(retries)
        self.check_baud = check_baud
        self.reconnect_interval = None if reconnect_interval is None else float(reconnect_interval)
        self.counters = ClientCounters()
        self._frames: deque[AScanFrame] = deque()
        self._replies: dict[int, Ack | Nak] = {}
        self._reports: dict[int, StatusReport] = {}
        self._pending: set[int] = set()
        self._settings: RadarSettings | None = None  # last settings the radar ACKed
        self._streaming = False  # START ACKed and no STOP since
        self._port_down = False  # the port failed and is not open again yet
        self._restore_due = False  # reopened: the radar's state is still to be checked
        self._next_try = 0.0  # monotonic time of the next reopen / restore attempt

    def _dispatch(self, msgs: list[Message]) -> None:
        for m in msgs:
            if isinstance(m, AScanFrame):
                self._frames.append(m)
                self.counters.frames_received += 1
            elif isinstance(m, (Ack, Nak)):
                if m.acked_seq in self._pending:
                    self._replies[m.acked_seq] = m
                else:
                    self.counters.unsolicited += 1
                    logger.debug("reply to seq %d that nothing waits for", m.acked_seq)
            elif isinstance(m, StatusReport):
                self._reports[m.request_seq] = m
            else:
                logger.debug("ignoring %s from the radar", type(m).__name__)

    def poll(self, timeout: float = 0.0) -> None:
        """Read what arrives within `timeout` [s] into the frame queue and reply table."""
        self._dispatch(self.link.receive(timeout))

    def request(self, msg: Start | Stop | Configure | StatusRequest) -> Ack:
        """Send `msg`, wait ack_timeout [s] per try for its ACK, retry; raise RadarNak or RadarTimeout."""
        seq = self.link.next_seq()
        data = encode(msg, seq)
        self.counters.requests += 1
        self._pending.add(seq)
        try:
            for attempt in range(self.retries + 1):
                if attempt:
                    self.counters.retries += 1
                    logger.info("no answer to %s seq %d, retry %d/%d", type(msg).__name__, seq, attempt,
                                self.retries)
                self.link.send_raw(data)
                deadline = time.monotonic() + self.ack_timeout
                while seq not in self._replies:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        break
                    self.poll(left)
                reply = self._replies.pop(seq, None)
                if isinstance(reply, Ack):
                    return reply
                if isinstance(reply, Nak):
                    self.counters.naks += 1
                    raise RadarNak(reply)
        finally:
            self._pending.discard(seq)
        self.counters.ack_timeouts += 1
        raise RadarTimeout(f"no ACK for {type(msg).__name__} (seq {seq}) after {self.retries + 1} tries of "
                           f"{self.ack_timeout} s")

    def configure(self, settings: RadarSettings) -> Ack:
        """Send CONFIGURE; first refuse (LinkBudgetError) settings the link's baud rate cannot carry."""
        if self.check_baud:
            check_link_budget(settings, self.link.baud)
        ack = self.request(Configure(settings))
        self._settings = settings
        return ack

    def start(self) -> Ack:
        """Send START (idempotent)."""
        ack = self.request(Start())
        self._streaming = True
        return ack

    def stop(self) -> Ack:
        """Send STOP (idempotent); frames sent before it stay queued for frames()."""
        self._streaming = False
        return self.request(Stop())

    def status(self, timeout: float | None = None) -> StatusReport:
        """Request and return the STATUS_REPORT (ACK as request(), then at most `timeout` [s] for the report)."""
        ack = self.request(StatusRequest())
        deadline = time.monotonic() + (self.ack_timeout if timeout is None else timeout)
        while ack.acked_seq not in self._reports:
            left = deadline - time.monotonic()
            if left <= 0:
                self.counters.ack_timeouts += 1
                raise RadarTimeout(f"no STATUS_REPORT for request seq {ack.acked_seq}")
            self.poll(left)
        return self._reports.pop(ack.acked_seq)

    # ----- reconnecting
    @property
    def _interval(self) -> float:
        """Seconds between reopen attempts (reconnect() without reconnect_interval: 0.2 s)."""
        return 0.2 if self.reconnect_interval is None else self.reconnect_interval

    @property
    def port_down(self) -> bool:
        """True while the port has failed and is not open again (reconnecting on)."""
        return self._port_down

    def _link_failed(self, e: LinkError) -> None:
        self.counters.link_errors += 1
        if not self._port_down:
            logger.warning("radar port failed (%s): reopening every %.2f s", e, self._interval)
        self._port_down = True
        self._restore_due = False
        self._next_try = time.monotonic()
        self.link.close()

    def _try_reopen(self) -> bool:
        """One attempt at opening the failed port again; True once it is open."""
        self._next_try = time.monotonic() + self._interval
        try:
            self.link.reopen()
        except LinkError as e:
            logger.debug("radar port not back yet: %s", e)
            return False
        self._port_down = False
        self._restore_due = True
        self._next_try = time.monotonic()
        self.counters.reconnects += 1
        logger.warning("radar port open again (reconnect %d)", self.counters.reconnects)
        return True

    def _restore(self) -> None:
        """After a reopen: the radar's STATUS_REPORT; restart the stream (configure first if needed) if it had
        been started and the radar is not streaming. Failures are counted and retried after reconnect_interval."""
        self._next_try = time.monotonic() + self._interval
        try:
            st = self.status()
            self.counters.restores += 1
            if self._streaming and st.state != DeviceState.STREAMING:
                logger.warning("radar %s after the reconnect: restarting the stream", DeviceState(st.state).name)
                if self._settings is not None and st.settings != self._settings:
                    self.configure(self._settings)
                self.start()
                self.counters.restarts += 1
        except (RadarTimeout, RadarNak) as e:
            self.counters.restore_failures += 1
            logger.warning("radar state after the reconnect unknown: %s (trying again)", e)
            return
        self._restore_due = False

    def reconnect(self, timeout: float) -> bool:
        """Reopen the port and restore the radar's state (as frames() does after a failure), trying for up to
        `timeout` [s]; True if done. For callers that got a LinkError (reconnecting off, or from request())."""
        deadline = time.monotonic() + timeout
        self._port_down, self._restore_due = True, False
        self.link.close()
        while time.monotonic() < deadline:
            try:
                if self._port_down:
                    self._try_reopen()
                if not self._port_down:
                    self._restore()
                    if not self._restore_due:
                        return True
            except LinkError as e:
                self._link_failed(e)
            time.sleep(max(0.0, min(self._next_try, deadline) - time.monotonic()))
        return False

    def _poll_or_reconnect(self, wait: float) -> None:
        """poll(wait); with reconnecting on, a failed port is reopened instead (at most one attempt per
        reconnect_interval, sleeping up to `wait` [s] between attempts)."""
        if self.reconnect_interval is None:
            self.poll(wait)
            return
        try:
            if self._port_down and time.monotonic() >= self._next_try:
                self._try_reopen()
            if self._port_down:
                time.sleep(max(0.0, min(wait, self._next_try - time.monotonic())))
                return
            if self._restore_due and time.monotonic() >= self._next_try:
                self._restore()
            self.poll(wait)
        except LinkError as e:
            self._link_failed(e)

    def frames(self, max_frames: int | None = None, idle_timeout: float = 1.0,
               duration: float | None = None) -> Iterator[AScanFrame]:
        """Yield A-scans in arrival order until max_frames, `duration` [s], or idle_timeout [s] without one
        (with reconnecting on, also while the port is down: counted as frame timeouts)."""
        n = 0
        end = None if duration is None else time.monotonic() + duration
        last = time.monotonic()
        while max_frames is None or n < max_frames:
            if self._frames:
                n += 1
                last = time.monotonic()
                yield self._frames.popleft()
                continue
            now = time.monotonic()
            if end is not None and now >= end:
                return
            if now - last >= idle_timeout:
                self.counters.frame_timeouts += 1
                logger.info("no A-scan for %.2f s", idle_timeout)
                return
            wait = idle_timeout - (now - last)
            if end is not None:
                wait = min(wait, end - now)
            self._poll_or_reconnect(max(0.0, wait))
