"""Host side of the radar link: control messages with ACK / NAK, timeouts and retries, and the A-scan stream.

Single-threaded: every call reads the link itself and returns by its deadline. A-scan frames that arrive while
waiting for an acknowledgement are queued and come out of `frames()` in order. A retry retransmits the same
bytes (same sequence number); every control message is idempotent, so the device simply answers again.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import asdict, dataclass

from hil.radar.frame_format import (Ack, AScanFrame, Configure, Message, MsgType, Nak, Reason, Start,
                                    StatusReport, StatusRequest, Stop, encode)
from hil.radar.link_budget import check_link_budget
from hil.radar.serial_link import SerialLink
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

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict."""
        return asdict(self)


class RadarClient:
    """Bench end of the radar link: configure / start / stop / status, then iterate A-scan frames."""

    def __init__(self, link: SerialLink, *, ack_timeout: float = 0.5, retries: int = 3,
                 check_baud: bool = True) -> None:
        self.link = link
        self.ack_timeout = float(ack_timeout)
        self.retries = int(retries)
        self.check_baud = check_baud
        self.counters = ClientCounters()
        self._frames: deque[AScanFrame] = deque()
        self._replies: dict[int, Ack | Nak] = {}
        self._reports: dict[int, StatusReport] = {}
        self._pending: set[int] = set()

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
        return self.request(Configure(settings))

    def start(self) -> Ack:
        """Send START (idempotent)."""
        return self.request(Start())

    def stop(self) -> Ack:
        """Send STOP (idempotent); frames sent before it stay queued for frames()."""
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

    def frames(self, max_frames: int | None = None, idle_timeout: float = 1.0,
               duration: float | None = None) -> Iterator[AScanFrame]:
        """Yield A-scans in arrival order until max_frames, `duration` [s], or idle_timeout [s] without one."""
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
            self.poll(max(0.0, wait))
