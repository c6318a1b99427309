"""Garbage datagrams for the robustness tests: random bytes, mutated, truncated and oversize real MAVLink 2 packets.

`garbage_datagrams(n, seed)` yields n (kind, datagram) pairs, deterministic for a seed, cheap enough for 10^6:
  random     1..300 random bytes (slices of a seeded random pool);
  mutated    a real packet with 1..3 distinct bytes changed (CRC-16 rejects it but for ~2^-16);
  truncated  a real packet (mutated or not: ArduPilot/PX4 packets a radio cut short) cut to 1..len-1 bytes;
  oversize   281..2048 bytes (1 in 50 of them up to 65507, the largest IPv4 UDP payload): a clean GCS HEARTBEAT
             first in half of them (`clean` counts those: each is one valid message the vehicle must decode), then
             mutated real packets and random runs.
The real packets are what a GCS sends a vehicle (COMMAND_LONG arm, MISSION_COUNT, PARAM_REQUEST_LIST,
MISSION_ITEM_INT, HEARTBEAT) from 255/190 to 1/1.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

M = mavlink2
KINDS = ("random", "mutated", "truncated", "oversize")
WEIGHTS = (0.40, 0.30, 0.20, 0.10)
MAX_UDP_PAYLOAD = 65507
MAX_MAVLINK2_PACKET = 280  # 10 header + 255 payload + 2 CRC + 13 signature


def real_packets() -> list[bytes]:
    """Packed GCS -> vehicle packets (255/190 to 1/1) that the garbage is made from."""
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    return [mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav),
            mav.mission_count_encode(1, 1, 3, 0).pack(mav), mav.param_request_list_encode(1, 1).pack(mav),
            mav.mission_item_int_encode(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, 1, 2, 3.0, 0).pack(mav),
            heartbeat()]


def heartbeat() -> bytes:
    """One clean GCS HEARTBEAT packet from 255/190."""
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    return mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE).pack(mav)


@dataclass
class GarbageStats:
    """What a garbage_datagrams run produced: datagrams and bytes per kind, clean HEARTBEATs embedded."""

    datagrams: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    bytes: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    clean: int = 0
    largest: int = 0

    @property
    def total(self) -> int:
        """Datagrams of all kinds."""
        return sum(self.datagrams.values())


def _mutate(rng: random.Random, pkt: bytes) -> bytearray:
    b = bytearray(pkt)
    for i in rng.sample(range(len(b)), min(rng.randint(1, 3), len(b))):  # distinct bytes: no flip undone
        b[i] ^= rng.randint(1, 255)
    return b


def garbage_datagrams(n: int, seed: int = 12, stats: GarbageStats | None = None) -> Iterator[tuple[str, bytes]]:
    """n (kind, datagram) pairs of the module doc's kinds, seeded; counts them into `stats` if given."""
    rng = random.Random(seed)
    pool = rng.randbytes(1 << 20)
    good, hb = real_packets(), heartbeat()
    st = stats if stats is not None else GarbageStats()

    def noise(k: int) -> bytes:
        o = rng.randrange(len(pool) - k)
        return pool[o:o + k]

    for kind in rng.choices(KINDS, WEIGHTS, k=n):
        if kind == "random":
            data = noise(rng.randint(1, 300))
        elif kind == "mutated":
            data = bytes(_mutate(rng, rng.choice(good)))
        elif kind == "truncated":
            p = rng.choice(good)
            b = _mutate(rng, p) if rng.random() < 0.5 else bytearray(p)
            data = bytes(b[:rng.randint(1, len(b) - 1)])
        else:
            size = rng.randint(8192, MAX_UDP_PAYLOAD) if rng.random() < 0.02 else \
                rng.randint(MAX_MAVLINK2_PACKET + 1, 2048)
            parts, k = [], 0
            if rng.random() < 0.5:
                parts.append(hb)
                k += len(hb)
                st.clean += 1
            while k < size:
                part = bytes(_mutate(rng, rng.choice(good))) if rng.random() < 0.5 else noise(rng.randint(1, 600))
                parts.append(part)
                k += len(part)
            data = b"".join(parts)[:size]
        st.datagrams[kind] += 1
        st.bytes[kind] += len(data)
        st.largest = max(st.largest, len(data))
        yield kind, data
