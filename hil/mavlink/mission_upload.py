"""Mission upload / download / verify over a VehicleLink with the MAVLink mission protocol (MISSION_ITEM_INT).

Upload: MISSION_COUNT, then answer each MISSION_REQUEST_INT (or legacy MISSION_REQUEST, answered with the INT
item) until MISSION_ACK. Duplicate requests are answered again; a silent vehicle gets the last message resent,
`retries` times per step, each wait `item_timeout` s. Download: MISSION_REQUEST_LIST, MISSION_COUNT, then
MISSION_REQUEST_INT per item. Errors raise MissionTransferError naming the item and the reason.
"""

from __future__ import annotations

import logging
import math
import queue
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hil.mavlink.connection import MAV
from hil.mavlink.link import VehicleLink

logger = logging.getLogger(__name__)

ITEM_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4",
               "x", "y", "z")
COMPARED = ("command", "frame", "param1", "param2", "param3", "param4", "x", "y", "z", "autocontinue")
_MISSION_TYPES = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT",
                  "MISSION_CURRENT", "MISSION_ITEM")


class MissionTransferError(RuntimeError):
    """A mission transfer failed: `seq` names the item (None: the whole mission), `reason` says why."""

    def __init__(self, reason: str, seq: int | None = None, ack_type: int | None = None):
        self.reason, self.seq, self.ack_type = reason, seq, ack_type
        where = "mission" if seq is None else f"mission item {seq}"
        super().__init__(f"{where}: {reason}")


class MissionMismatchError(MissionTransferError):
    """The mission read back differs from the one uploaded; `diffs` lists (seq, field, sent, read)."""

    def __init__(self, diffs: list[tuple[int | None, str, Any, Any]]):
        self.diffs = diffs
        lines = [f"  item {s}: {f}: sent {a!r}, read back {b!r}" for s, f, a, b in diffs[:50]]
        more = f"\n  ... {len(diffs) - 50} more" if len(diffs) > 50 else ""
        super().__init__(f"read-back differs in {len(diffs)} place(s):\n" + "\n".join(lines) + more,
                         seq=diffs[0][0] if diffs else None)


def ack_name(ack_type: int) -> str:
    """MAV_MISSION_RESULT name of an ack type number."""
    e = MAV.enums["MAV_MISSION_RESULT"].get(ack_type)
    return e.name if e is not None else f"MAV_MISSION_RESULT {ack_type}"


def item_dict(item: Mapping[str, Any] | Any) -> dict[str, Any]:
    """A mission item (field dict or pymavlink MISSION_ITEM_INT message) as a dict of ITEM_FIELDS."""
    get = item.get if isinstance(item, Mapping) else (lambda k, d=None: getattr(item, k, d))
    d = {k: get(k, 0) for k in ITEM_FIELDS}
    missing = [k for k in ("seq", "frame", "command", "x", "y", "z") if get(k, None) is None]
    if missing:
        raise ValueError(f"mission item {d.get('seq')!r} lacks {missing}")
    for k in ("seq", "frame", "command", "current", "autocontinue", "x", "y"):
        d[k] = int(d[k])
    for k in ("param1", "param2", "param3", "param4", "z"):
        d[k] = float("nan") if d[k] is None else float(d[k])  # JSON null is NaN (e.g. yaw "unchanged")
    return d


def normalise_items(items: Sequence[Mapping[str, Any] | Any]) -> list[dict[str, Any]]:
    """Items as dicts, checked to be numbered 0..N-1 in order."""
    out = [item_dict(i) for i in items]
    bad = [(k, d["seq"]) for k, d in enumerate(out) if d["seq"] != k]
    if bad:
        raise ValueError(f"mission items must have seq 0..N-1 in order; position {bad[0][0]} has seq {bad[0][1]}")
    return out


def _same(a: Any, b: Any, field: str) -> bool:
    if field in ("param1", "param2", "param3", "param4", "z"):
        a, b = float(a), float(b)
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b or math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6)  # float32 on the wire
    return int(a) == int(b)


def compare_missions(sent: Sequence[Mapping[str, Any] | Any],
                     read: Sequence[Mapping[str, Any] | Any]) -> list[tuple[int | None, str, Any, Any]]:
    """Differences (seq, field, sent, read) between two missions; [] if they agree item by item."""
    a, b = [item_dict(i) for i in sent], [item_dict(i) for i in read]
    diffs: list[tuple[int | None, str, Any, Any]] = []
    if len(a) != len(b):
        diffs.append((None, "count", len(a), len(b)))
    for s, (x, y) in enumerate(zip(a, b)):
        for f in COMPARED:
            if not _same(x[f], y[f], f):
                diffs.append((s, f, x[f], y[f]))
    return diffs


@dataclass
class MissionClient:
    """Mission protocol client on a VehicleLink; timeouts in s, retries per step."""

    link: VehicleLink
    item_timeout: float = 1.0
    retries: int = 5
    mission_type: int = MAV.MAV_MISSION_TYPE_MISSION

    # ---- plumbing ----
    def _target(self) -> tuple[int, int]:
        if self.link.target_system is None:
            raise MissionTransferError("no vehicle heartbeat yet (target system unknown)")
        return self.link.target_system, self.link.target_component

    def _open_queue(self) -> tuple[queue.Queue, Any]:
        q: queue.Queue = queue.Queue()
        ts, tc = self._target()

        def put(msg: Any) -> None:
            if msg.get_srcSystem() == ts and getattr(msg, "target_system", self.link.source_system) in (
                    self.link.source_system, 0) and getattr(msg, "mission_type", 0) == self.mission_type:
                q.put(msg)
        for t in _MISSION_TYPES:
            self.link.add_callback(t, put)
        return q, put

    def _close_queue(self, put: Any) -> None:
        for t in _MISSION_TYPES:
            self.link.remove_callback(t, put)

    def _send(self, msg: Any) -> None:
        if not self.link.send(msg):
            logger.warning("could not send %s", msg.get_type())

    def _item_msg(self, d: Mapping[str, Any]) -> Any:
        ts, tc = self._target()
        return MAV.MAVLink_mission_item_int_message(
            ts, tc, d["seq"], d["frame"], d["command"], d["current"], d["autocontinue"], d["param1"], d["param2"],
            d["param3"], d["param4"], d["x"], d["y"], d["z"], self.mission_type)

    # ---- upload ----
    def upload(self, items: Sequence[Mapping[str, Any] | Any]) -> float:
        """Upload the mission (seq 0..N-1); returns the time taken [s]; raises MissionTransferError."""
        mission = normalise_items(items)
        n = len(mission)
        ts, tc = self._target()
        t0 = time.monotonic()
        q, put = self._open_queue()
        try:
            count = MAV.MAVLink_mission_count_message(ts, tc, n, self.mission_type)
            self._send(count)
            last_sent, last_seq, misses, highest = count, None, 0, -1
            while True:
                try:
                    msg = q.get(timeout=self.item_timeout)
                except queue.Empty:
                    misses += 1
                    if misses > self.retries:
                        nxt = highest + 1
                        raise MissionTransferError(
                            f"timeout: no request or ack after {self.retries} retries of "
                            f"{self.item_timeout:.2f} s each (last sent {last_sent.get_type()})",
                            seq=nxt if nxt < n else last_seq)
                    logger.info("mission upload: no answer, resending %s (retry %d)", last_sent.get_type(), misses)
                    self._send(last_sent)
                    continue
                mtype = msg.get_type()
                if mtype in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                    s = int(msg.seq)
                    if not 0 <= s < n:
                        raise MissionTransferError(f"vehicle requested item {s} of a {n}-item mission", seq=s)
                    if s <= highest:
                        logger.debug("duplicate request for item %d", s)
                    if s > highest:
                        misses = 0  # progress
                    highest = max(highest, s)
                    last_sent, last_seq = self._item_msg(mission[s]), s
                    self._send(last_sent)
                elif mtype == "MISSION_ACK":
                    if msg.type == MAV.MAV_MISSION_ACCEPTED:
                        if n and highest < n - 1:
                            raise MissionTransferError(f"vehicle accepted after item {highest} of {n}", seq=highest)
                        dt = time.monotonic() - t0
                        logger.info("uploaded %d items in %.3f s", n, dt)
                        return dt
                    raise MissionTransferError(f"MISSION_ACK {ack_name(msg.type)}", seq=last_seq,
                                               ack_type=int(msg.type))
        finally:
            self._close_queue(put)

    # ---- download ----
    def download(self) -> list[dict[str, Any]]:
        """Read the vehicle's mission back as item dicts; raises MissionTransferError."""
        ts, tc = self._target()
        q, put = self._open_queue()
        try:
            req = MAV.MAVLink_mission_request_list_message(ts, tc, self.mission_type)
            n = self._exchange(q, req, lambda m: m.get_type() == "MISSION_COUNT", None).count
            items: list[dict[str, Any]] = []
            for s in range(n):
                r = MAV.MAVLink_mission_request_int_message(ts, tc, s, self.mission_type)
                m = self._exchange(q, r, lambda m, s=s: m.get_type() == "MISSION_ITEM_INT" and m.seq == s, s)
                items.append(item_dict(m))
            self._send(MAV.MAVLink_mission_ack_message(ts, tc, MAV.MAV_MISSION_ACCEPTED, self.mission_type))
            return items
        finally:
            self._close_queue(put)

    def _exchange(self, q: queue.Queue, request: Any, match: Any, seq: int | None) -> Any:
        for attempt in range(self.retries + 1):
            self._send(request)
            end = time.monotonic() + self.item_timeout
            while (left := end - time.monotonic()) > 0:
                try:
                    msg = q.get(timeout=left)
                except queue.Empty:
                    break
                if msg.get_type() == "MISSION_ACK" and msg.type != MAV.MAV_MISSION_ACCEPTED:
                    raise MissionTransferError(f"MISSION_ACK {ack_name(msg.type)}", seq=seq, ack_type=int(msg.type))
                if match(msg):
                    return msg
        raise MissionTransferError(f"timeout: no answer to {request.get_type()} after {self.retries} retries "
                                   f"of {self.item_timeout:.2f} s each", seq=seq)

    def upload_and_verify(self, items: Sequence[Mapping[str, Any] | Any]) -> float:
        """Upload, read back and compare item by item; returns the upload time [s]; MissionMismatchError on a diff."""
        dt = self.upload(items)
        diffs = compare_missions(items, self.download())
        if diffs:
            raise MissionMismatchError(diffs)
        return dt

    # ---- clear / set current ----
    def clear_all(self) -> None:
        """Clear the vehicle's mission (MISSION_CLEAR_ALL, expects MISSION_ACK accepted)."""
        ts, tc = self._target()
        q, put = self._open_queue()
        try:
            self._exchange(q, MAV.MAVLink_mission_clear_all_message(ts, tc, self.mission_type),
                           lambda m: m.get_type() == "MISSION_ACK", None)
        finally:
            self._close_queue(put)

    clear = clear_all

    def set_current(self, seq: int) -> None:
        """Make item `seq` current (MISSION_SET_CURRENT, expects MISSION_CURRENT with that seq)."""
        ts, tc = self._target()
        q, put = self._open_queue()
        try:
            self._exchange(q, MAV.MAVLink_mission_set_current_message(ts, tc, seq),
                           lambda m: m.get_type() == "MISSION_CURRENT" and m.seq == seq, seq)
        finally:
            self._close_queue(put)
