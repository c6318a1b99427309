"""MAVLink 2 message signing of one pymavlink connection, from a 32-byte key file; independent of the link.

`configure_signing(conn, key)` signs every outgoing message (the link id given, the timestamp in 10 us units since
2015-01-01 00:00 UTC as the MAVLink signing spec says, kept monotonic by pymavlink) and rejects incoming unsigned
or wrongly signed messages; `SigningCounters` counts them. Used by the bench link and by the twin vehicle alike.

Unsigned whitelist: pymavlink's `allow_unsigned_callback` only sees the message id, so it admits an unsigned
(or wrongly signed) copy forged by anyone in radio range of *any* whitelisted type. The whitelist may therefore
hold only types that command nothing: by default RADIO_STATUS (injected unsigned by SiK radios, used only for
link-quality display); HEARTBEAT is refused too (a forged GCS heartbeat would mask the vehicle's GCS failsafe).

Known pymavlink weakness: `check_signature` records a stream's timestamp before comparing the signature, so a
forged packet with a far-future timestamp makes later genuine packets of that (link, sysid, compid) look replayed;
a counter jump in `bad_signature` followed by rejections is the symptom (restart the link to clear it).
"""

from __future__ import annotations

import logging
import os
import secrets
import stat
import time
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink import mavutil

from hil.mavlink.connection import MAV

logger = logging.getLogger(__name__)

KEY_LEN = 32  # bytes, the MAVLink 2 secret key
SIGNING_EPOCH_UNIX_S = 1420070400.0  # 2015-01-01 00:00 UTC, the origin of signing timestamps [s]
# the only types ever admitted unsigned: telemetry that commands nothing (see the module docstring)
VETTED_UNSIGNED = frozenset({"RADIO_STATUS"})
DEFAULT_UNSIGNED_WHITELIST = frozenset({"RADIO_STATUS"})


class SigningKeyError(ValueError):
    """A key file that is missing, of the wrong length or otherwise unusable."""


def create_key_file(path: str | os.PathLike, *, overwrite: bool = False) -> bytes:
    """Write a new random 32-byte key to `path` with mode 0600 and return it."""
    p = Path(path)
    key = secrets.token_bytes(KEY_LEN)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    fd = os.open(p, flags, 0o600)
    try:
        os.write(fd, key)
    finally:
        os.close(fd)
    os.chmod(p, 0o600)  # O_CREAT honours the umask; an overwritten file keeps its old mode otherwise
    logger.info("created signing key file %s", p)
    return key


def load_key_file(path: str | os.PathLike) -> bytes:
    """Read a 32-byte key file; raise SigningKeyError naming the file if it is not exactly 32 bytes."""
    p = Path(path)
    try:
        key = p.read_bytes()
    except OSError as e:
        raise SigningKeyError(f"signing key file {p}: cannot read ({e.strerror})") from e
    if len(key) != KEY_LEN:
        raise SigningKeyError(f"signing key file {p}: {len(key)} bytes, a MAVLink 2 key is exactly {KEY_LEN} bytes "
                              f"(create one with hil.mavlink.signing.create_key_file)")
    mode = stat.S_IMODE(p.stat().st_mode)
    if mode & 0o077:
        logger.warning("signing key file %s is readable by others (mode %o); chmod 600 it", p, mode)
    return key


def _msg_ids(names: frozenset[str]) -> dict[int, str]:
    ids = {}
    for name in names:
        attr = f"MAVLINK_MSG_ID_{name}"
        if not hasattr(MAV, attr):
            raise ValueError(f"unknown MAVLink message type {name!r} in the unsigned whitelist")
        ids[getattr(MAV, attr)] = name
    return ids


@dataclass
class SigningCounters:
    """Incoming-signature counters of one connection (message counts)."""

    rejected_unsigned: int = 0
    rejected_bad_signature: int = 0
    admitted_unsigned: dict[str, int] = field(default_factory=dict)
    _mav: object = field(default=None, repr=False)
    _good_base: int = field(default=0, repr=False)  # counts of connections closed before (re-opened links)
    _bad_base: int = field(default=0, repr=False)

    @property
    def good_signature(self) -> int:
        """Messages accepted with a valid signature."""
        return self._good_base + (int(self._mav.signing.goodsig_count) if self._mav is not None else 0)

    @property
    def bad_signature(self) -> int:
        """Messages whose signature failed (wrong key, replayed or old timestamp), admitted or not."""
        return self._bad_base + (int(self._mav.signing.badsig_count) if self._mav is not None else 0)

    def _rebind(self, mav: object) -> None:
        if self._mav is not None and self._mav is not mav:
            self._good_base += int(self._mav.signing.goodsig_count)
            self._bad_base += int(self._mav.signing.badsig_count)
        self._mav = mav

    @property
    def rejected(self) -> int:
        """All rejected messages (unsigned or badly signed, not whitelisted)."""
        return self.rejected_unsigned + self.rejected_bad_signature


def signing_timestamp(unix_s: float) -> int:
    """MAVLink 2 signing timestamp [10 us units since 2015-01-01 00:00 UTC] of a Unix time [s]."""
    return int(max(unix_s - SIGNING_EPOCH_UNIX_S, 0.0) * 100_000)


def configure_signing(conn: mavutil.mavfile | MAV.MAVLink, key: bytes, *, link_id: int = 0,
                      sign_outgoing: bool = True,
                      unsigned_whitelist: frozenset[str] | set[str] = DEFAULT_UNSIGNED_WHITELIST,
                      initial_timestamp: int | None = None,
                      counters: SigningCounters | None = None) -> SigningCounters:
    """Sign the outgoing messages of a connection (or a bare MAVLink parser) and reject unsigned/badly signed
    incoming ones; returns live counters.

    Pass the `counters` of a previous connection (a re-opened link) to keep counting in them; several parsers
    of one endpoint (the twin's one per peer) may share counters, whose signature totals then follow the latest.
    """
    if not isinstance(key, (bytes, bytearray)) or len(key) != KEY_LEN:
        raise SigningKeyError(f"a MAVLink 2 signing key is exactly {KEY_LEN} bytes, got "
                              f"{len(key) if hasattr(key, '__len__') else type(key).__name__}")
    if not 0 <= link_id <= 255:
        raise ValueError(f"link_id must be 0..255, got {link_id}")
    whitelist = frozenset(unsigned_whitelist)
    unsafe = whitelist - VETTED_UNSIGNED
    if unsafe:
        raise ValueError(f"refusing to admit unsigned {sorted(unsafe)}: pymavlink admits forged copies of any "
                         f"whitelisted type; only {sorted(VETTED_UNSIGNED)} (they command nothing) may be listed")
    allowed = _msg_ids(whitelist)
    mav = conn.mav if isinstance(conn, mavutil.mavfile) else conn
    counters = counters if counters is not None else SigningCounters()
    counters._rebind(mav)
    last_badsig = [mav.signing.badsig_count]

    def allow_unsigned(mav, msg_id: int) -> bool:
        bad_sig = mav.signing.badsig_count != last_badsig[0]  # pymavlink counts a bad signature just before
        last_badsig[0] = mav.signing.badsig_count
        name = allowed.get(msg_id)
        if name is not None:
            counters.admitted_unsigned[name] = counters.admitted_unsigned.get(name, 0) + 1
            return True
        if bad_sig:
            counters.rejected_bad_signature += 1
        else:
            counters.rejected_unsigned += 1
        logger.debug("rejected %s message id %d", "badly signed" if bad_sig else "unsigned", msg_id)
        return False

    sig = mav.signing  # what mavutil.mavfile.setup_signing sets, for a connection and a bare parser alike
    sig.secret_key, sig.sign_outgoing, sig.allow_unsigned_callback = bytes(key), sign_outgoing, allow_unsigned
    sig.link_id = link_id
    sig.timestamp = signing_timestamp(time.time()) if initial_timestamp is None else int(initial_timestamp)
    logger.info("MAVLink 2 signing on (link id %d, unsigned admitted: %s)", link_id, sorted(whitelist) or "none")
    return counters
