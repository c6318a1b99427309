"""MAVLink mission protocol, vehicle side: upload, download, clear, set current (per mission type).

Upload: MISSION_COUNT -> MISSION_REQUEST_INT seq 0..n-1 (each re-sent after `retry_s` wall seconds, up to
`retries` times) -> MISSION_ITEM_INT (or MISSION_ITEM) -> MISSION_ACK ACCEPTED; the new mission is handed to
`on_mission` (type 0 only). Download: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST(_INT) seq ->
MISSION_ITEM_INT with exactly one item marked current. The server builds messages with `mav` (a pymavlink
MAVLink object) and returns (message, peer) pairs; it does no I/O.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from hil.twin.mission_legs import Item

logger = logging.getLogger(__name__)

ACCEPTED, ERROR, NO_SPACE, INVALID_SEQUENCE, DENIED, OPERATION_CANCELLED = 0, 1, 4, 13, 14, 15
MAX_ITEMS = 1000


@dataclass
class _Upload:
    peer: Any
    sysid: int
    compid: int
    mission_type: int
    count: int
    items: list = field(default_factory=list)
    last_request: float = 0.0
    tries: int = 0


class MissionServer:
    """Stored missions (by type) and the upload state machine."""

    def __init__(self, mav: Any, on_mission: Callable[[list[Item]], None], *, retry_s: float = 0.5,
                 retries: int = 5) -> None:
        self.mav, self.on_mission = mav, on_mission
        self.retry_s, self.retries = float(retry_s), int(retries)
        self.missions: dict[int, list[Item]] = {0: [], 1: [], 2: []}
        self.current_seq = 0
        self.upload: _Upload | None = None
        self.uploads_done = 0

    def _req(self, u: _Upload) -> tuple:
        u.last_request = time.monotonic()
        u.tries += 1
        return (self.mav.mission_request_int_encode(u.sysid, u.compid, len(u.items), u.mission_type), u.peer)

    def _ack(self, peer: Any, sysid: int, compid: int, result: int, mission_type: int) -> tuple:
        return (self.mav.mission_ack_encode(sysid, compid, result, mission_type), peer)

    def handle(self, msg: Any, peer: Any) -> list[tuple]:
        """Answers to one mission-protocol message from `peer`."""
        t = msg.get_type()
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if t == "MISSION_COUNT":
            if mtype not in self.missions or msg.count > MAX_ITEMS:
                return [self._ack(peer, sysid, compid, NO_SPACE if mtype in self.missions else ERROR, mtype)]
            if msg.count == 0:
                self._store(mtype, [])
                return [self._ack(peer, sysid, compid, ACCEPTED, mtype)]
            self.upload = _Upload(peer, sysid, compid, mtype, int(msg.count))
            return [self._req(self.upload)]
        if t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            u = self.upload
            if u is None or mtype != u.mission_type:
                return []
            if msg.seq != len(u.items):
                return [self._req(u)] if msg.seq > len(u.items) else []  # a repeat of one we have: ignore
            u.items.append(Item.from_msg(msg))
            u.tries = 0
            if len(u.items) < u.count:
                return [self._req(u)]
            self.upload = None
            self._store(mtype, u.items)
            return [self._ack(peer, sysid, compid, ACCEPTED, mtype)]
        if t == "MISSION_REQUEST_LIST":
            return [(self.mav.mission_count_encode(sysid, compid, len(self.missions.get(mtype, [])), mtype), peer)]
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            items = self.missions.get(mtype, [])
            if not 0 <= msg.seq < len(items):
                return [self._ack(peer, sysid, compid, INVALID_SEQUENCE, mtype)]
            it = items[msg.seq]
            current = 1 if (mtype == 0 and it.seq == self.current_seq) else 0
            m = self.mav.mission_item_int_encode(sysid, compid, it.seq, it.frame, it.command, current,
                                                 it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                 it.x, it.y, it.z, mtype)
            return [(m, peer)]
        if t == "MISSION_CLEAR_ALL":
            self._store(mtype if mtype in self.missions else 0, [])
            return [self._ack(peer, sysid, compid, ACCEPTED, mtype)]
        return []  # MISSION_ACK from a download: nothing to do

    def _store(self, mtype: int, items: list[Item]) -> None:
        self.missions[mtype] = list(items)
        if mtype == 0:
            self.current_seq = 0
            self.uploads_done += 1
            self.on_mission(self.missions[0])
        logger.info("mission type %d stored: %d items", mtype, len(items))

    def tick(self) -> list[tuple]:
        """Re-send an unanswered item request, or give the upload up after `retries` tries."""
        u = self.upload
        if u is None or time.monotonic() - u.last_request < self.retry_s:
            return []
        if u.tries >= self.retries:
            self.upload = None
            logger.warning("mission upload abandoned at item %d of %d", len(u.items), u.count)
            return [self._ack(u.peer, u.sysid, u.compid, OPERATION_CANCELLED, u.mission_type)]
        return [self._req(u)]
