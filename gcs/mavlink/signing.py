"""MAVLink 2 signing: the key file, and the incoming check in ArduPilot's order.

Key file: 32 raw bytes, or 64 hex digits, or any other text, whose SHA-256 is the key (MAVProxy's
``signing setup PASSPHRASE`` convention). Timestamps are 10 µs units since 2015-01-01 (mavlink-notes §5).

``check_signature`` replaces pymavlink's (2.4.x), which records a stream's timestamp *before* it checks the
signature, so one forged packet with a far-future timestamp makes every genuine packet of that stream look
old (a denial of service). ArduPilot (``mavlink_signature_check``) checks the signature first; so does this.
Unsigned packets pass only where ``allow_unsigned_callback`` says so (ArduPilot: RADIO_STATUS only).
"""
import hashlib
import time
from pathlib import Path

RADIO_STATUS = 109
EPOCH_2015_S = 1420070400
NEW_STREAM_WINDOW = 6000 * 1000            # a new stream may lag our clock by at most one minute (10 µs units)


def load_key(path) -> bytes:
    """The 32-byte secret key from FILE (raw, hex, or a passphrase hashed with SHA-256)."""
    data = Path(path).read_bytes()
    if len(data) == 32:
        return data
    text = data.decode("utf-8", "replace").strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    if not text:
        raise ValueError(f"{path}: empty signing key file")
    return hashlib.sha256(text.encode()).digest()


def now_timestamp() -> int:
    return int((max(time.time(), EPOCH_2015_S) - EPOCH_2015_S) * 100_000)


def check_signature(mav, msgbuf, src_system: int, src_component: int) -> bool:
    """True if msgbuf's signature is ours and its timestamp is newer than its stream's (link, sysid, compid)."""
    signing = mav.signing
    h = hashlib.new("sha256")
    h.update(signing.secret_key)
    h.update(msgbuf[:-6])
    if h.digest()[:6] != bytes(msgbuf[-6:]):
        return False
    tlow, thigh = mav.mav_sign_unpacker.unpack(msgbuf[-12:-6])
    timestamp = tlow + (thigh << 32)
    key = (msgbuf[-13], src_system, src_component)
    last = signing.stream_timestamps.get(key)
    if last is not None and timestamp <= last:
        return False                        # replayed or reordered
    if last is None and timestamp + NEW_STREAM_WINDOW < signing.timestamp:
        return False                        # a "new" stream from the past: a replay
    signing.stream_timestamps[key] = timestamp
    signing.timestamp = max(signing.timestamp, timestamp)
    return True


def setup(mav, key: bytes, allow_unsigned, link_id: int = 0, sign_outgoing: bool = True) -> None:
    """Key a pymavlink MAVLink object: sign what it sends, check what it parses with check_signature."""
    s = mav.signing
    s.secret_key, s.sign_outgoing, s.allow_unsigned_callback = key, sign_outgoing, allow_unsigned
    s.link_id, s.timestamp = link_id, now_timestamp()
    mav.check_signature = lambda msgbuf, src, comp: check_signature(mav, msgbuf, src, comp)


def radio_status_only(mav, msg_id: int) -> bool:
    """ArduPilot's rule once keyed: of unsigned packets only RADIO_STATUS is accepted."""
    return msg_id == RADIO_STATUS


def any_unsigned(mav, msg_id: int) -> bool:
    return True
