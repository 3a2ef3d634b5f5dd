"""Message authentication for the control path, MAVLink-2-signing style (ROS-free).

DDS Security is not available with the Fast DDS of these wheels (``docs/security.md``), so
the graph authenticates its control messages itself. Each one carries the sender's identity,
a counter and a tag: HMAC-SHA256, truncated to :data:`TAG_BYTES`, over a domain label, the
channel (topic or service), the sender, the counter and the message's content. A receiver
refuses a message whose tag is missing or wrong, whose sender may not use the channel, or
whose counter is not above the last one it accepted from that sender on that channel
(replays and reordering). Keys are per sender and provisioned out of band, as files with
owner-only permissions (:func:`write_keystore`, :func:`load_key`).

Nothing here imports rclpy: the nodes turn messages into plain values
(:mod:`flutter_node_common.message_auth`) and call :class:`Signer` and :class:`Verifier`.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
import struct
import time
from collections import Counter
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping, Sequence

__all__ = [
    'ALLOWED_SENDERS',
    'IDENTITIES',
    'KEY_BYTES',
    'TAG_BYTES',
    'KeystoreError',
    'Refusal',
    'Signer',
    'Verifier',
    'canonical_bytes',
    'compute_tag',
    'key_path',
    'load_key',
    'load_keys',
    'write_keystore',
]

#: Tag length [bytes]. MAVLink 2 keeps 6 bytes of the HMAC; 16 keep forgery at 2^-128.
TAG_BYTES = 16
#: Key length [bytes] (the HMAC-SHA256 block size would allow up to 64).
KEY_BYTES = 32
#: Binds a tag to this protocol and version: a tag of another use of the key never verifies.
_DOMAIN = b'flutter-str/auth/v1'

#: The graph's identities: one key each (``operator`` is a person's tool, e.g. a release).
IDENTITIES = ('plant', 'str', 'supervisor', 'operator')
#: Who may send on each authenticated channel. Anyone else is refused before the tag is even
#: checked: only the STR commands the aileron, only the supervisor releases the stores.
ALLOWED_SENDERS: dict[str, frozenset[str]] = {
    'aileron_command': frozenset({'str'}),
    'stores_release': frozenset({'supervisor'}),
    'supervisor_status': frozenset({'supervisor'}),
    'set_controller_mode': frozenset({'supervisor'}),
    'release_stores': frozenset({'operator'}),
}

Value = bool | int | float | str | bytes | None


class KeystoreError(ValueError):
    """A key file or keystore is missing, unreadable, too open or malformed."""


class Refusal(Enum):
    """Why a message was refused (the value is the name used in counts and logs)."""

    MISSING = 'missing_tag'  # no sender or an all-zero tag: an unauthenticated sender
    NOT_ALLOWED = 'sender_not_allowed'  # the claimed sender may not use this channel
    UNKNOWN_SENDER = 'unknown_sender'  # allowed in principle, but no key for it here
    BAD_TAG = 'bad_tag'  # the tag does not match the content (forged or altered)
    REPLAY = 'replay'  # counter not above the last accepted one: replayed or reordered


def _encode(value: Value | Sequence[Value], out: bytearray) -> None:
    # Type-tagged and length-prefixed: no two different value lists give the same bytes.
    if isinstance(value, bool):
        kind, payload = b'b', b'\x01' if value else b'\x00'
    elif isinstance(value, int):
        kind, payload = b'i', str(value).encode('ascii')
    elif isinstance(value, float):
        kind, payload = b'f', struct.pack('>d', value)  # the IEEE bits: -0.0 and NaN as sent
    elif isinstance(value, str):
        kind, payload = b's', value.encode('utf-8')
    elif isinstance(value, bytes | bytearray):
        kind, payload = b'y', bytes(value)
    elif value is None:
        kind, payload = b'n', b''
    else:
        out += b'l' + struct.pack('>I', len(value))
        for item in value:
            _encode(item, out)
        return
    out += kind + struct.pack('>I', len(payload)) + payload


def canonical_bytes(values: Iterable[Value | Sequence[Value]]) -> bytes:
    """The unambiguous byte form of a message's content (its field values in order)."""
    out = bytearray()
    for value in values:
        _encode(value, out)
    return bytes(out)


def compute_tag(key: bytes, *, channel: str, sender: str, counter: int, content: bytes) -> bytes:
    """HMAC-SHA256 over domain, channel, sender, counter and content, truncated."""
    header = canonical_bytes((channel, sender, counter))
    mac = hmac.new(key, _DOMAIN + header + content, hashlib.sha256)
    return mac.digest()[:TAG_BYTES]


@dataclass
class Signer:
    """Signs one sender's messages; its counter increases over all its channels.

    The counter starts at the wall clock in microseconds (as MAVLink's timestamp), so a
    restarted node continues above what its receivers last accepted.
    """

    key: bytes
    sender: str
    counter: int = field(default_factory=lambda: time.time_ns() // 1000)

    def sign(self, channel: str, content: bytes) -> tuple[int, bytes]:
        """Return ``(counter, tag)`` for one message on ``channel``."""
        self.counter += 1
        tag = compute_tag(
            self.key, channel=channel, sender=self.sender, counter=self.counter, content=content
        )
        return self.counter, tag


@dataclass
class Verifier:
    """Checks one channel's messages; counts every refusal by reason and sender."""

    channel: str
    keys: Mapping[str, bytes]
    #: Counters at or below it are refused before any message is accepted: the run's start
    #: [us]. Without it the first message of a sender was taken whatever its counter, so a
    #: message recorded in an earlier run with the same keys was accepted at sample 0.
    floor: int = -1
    accepted: int = 0
    refused: Counter[tuple[Refusal, str]] = field(default_factory=Counter)
    _last: dict[str, int] = field(default_factory=dict)

    def check(self, *, sender: str, counter: int, tag: bytes, content: bytes) -> Refusal | None:
        """``None`` if the message is authentic and new (then it is accepted), else why not."""
        refusal = self._refusal(sender, counter, tag, content)
        if refusal is None:
            self._last[sender] = counter
            self.accepted += 1
        else:
            self.refused[refusal, sender] += 1
        return refusal

    def _refusal(self, sender: str, counter: int, tag: bytes, content: bytes) -> Refusal | None:
        if not sender or not any(tag):
            return Refusal.MISSING
        if sender not in ALLOWED_SENDERS.get(self.channel, frozenset()):
            return Refusal.NOT_ALLOWED
        key = self.keys.get(sender)
        if key is None:
            return Refusal.UNKNOWN_SENDER
        expected = compute_tag(
            key, channel=self.channel, sender=sender, counter=counter, content=content
        )
        if not hmac.compare_digest(expected, bytes(tag)):
            return Refusal.BAD_TAG
        # After the tag: an attacker cannot move the window with forged counters.
        if counter <= self._last.get(sender, self.floor):
            return Refusal.REPLAY
        return None

    @property
    def refused_total(self) -> int:
        """Messages refused on this channel, for every reason."""
        return sum(self.refused.values())


def key_path(keystore: Path, identity: str) -> Path:
    """Where ``identity``'s key lives in a keystore directory."""
    return keystore / f'{identity}.key'


def _check_private(path: Path, *, directory: bool) -> os.stat_result:
    try:
        info = path.stat()
    except FileNotFoundError as error:
        kind = 'keystore directory' if directory else 'key file'
        raise KeystoreError(f'{kind} {path} does not exist') from error
    except OSError as error:
        raise KeystoreError(f'cannot read {path}: {error}') from error
    if directory != stat.S_ISDIR(info.st_mode) or not (directory or stat.S_ISREG(info.st_mode)):
        raise KeystoreError(f'{path} is not a {"directory" if directory else "regular file"}')
    if info.st_uid != os.getuid():
        raise KeystoreError(f'{path} is owned by uid {info.st_uid}, not by this user')
    if info.st_mode & 0o077:
        raise KeystoreError(
            f'{path} is accessible by others (mode {stat.S_IMODE(info.st_mode):04o}); '
            f'keys must be owner-only: chmod {"700" if directory else "600"} {path}'
        )
    return info


def load_key(path: Path) -> bytes:
    """Read one key file (hex text), refusing it unless it and its folder are owner-only."""
    _check_private(path.parent, directory=True)
    _check_private(path, directory=False)
    text = path.read_text().strip()
    try:
        key = bytes.fromhex(text)
    except ValueError as error:
        raise KeystoreError(f'{path}: not a hex key') from error
    if len(key) != KEY_BYTES:
        raise KeystoreError(f'{path}: key of {len(key)} bytes, expected {KEY_BYTES}')
    return key


def load_keys(keystore: Path, identities: Iterable[str]) -> dict[str, bytes]:
    """The keys of ``identities`` from a keystore directory (each checked by :func:`load_key`)."""
    return {name: load_key(key_path(keystore, name)) for name in identities}


def write_keystore(keystore: Path, identities: Iterable[str] = IDENTITIES) -> None:
    """Create a keystore directory (0700) with a fresh random key per identity (0600)."""
    keystore.mkdir(mode=0o700, parents=True, exist_ok=True)
    keystore.chmod(0o700)
    for name in identities:
        path = key_path(keystore, name)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, 'w') as handle:
            handle.write(secrets.token_bytes(KEY_BYTES).hex() + '\n')
        path.chmod(0o600)
