"""The MAC and replay rules of the control path (flutter_node_common.authentication)."""

from __future__ import annotations

import hashlib
import hmac
from typing import TYPE_CHECKING

import pytest

from flutter_node_common.authentication import (
    TAG_BYTES,
    KeystoreError,
    Refusal,
    Signer,
    Verifier,
    canonical_bytes,
    compute_tag,
    load_key,
    load_keys,
    write_keystore,
)

if TYPE_CHECKING:
    from pathlib import Path

KEY, OTHER = bytes(range(32)), bytes(range(1, 33))
CONTENT = canonical_bytes((7, 0.05, True, 'aileron'))


def _verifier() -> Verifier:
    return Verifier(channel='aileron_command', keys={'str': KEY})


def test_tag_is_truncated_hmac_sha256_over_label_channel_sender_counter_content() -> None:
    # Independent computation with hmac/hashlib of the documented input.
    header = canonical_bytes(('aileron_command', 'str', 5))
    expected = hmac.new(KEY, b'flutter-str/auth/v1' + header + CONTENT, hashlib.sha256).digest()
    tag = compute_tag(KEY, channel='aileron_command', sender='str', counter=5, content=CONTENT)
    assert tag == expected[:TAG_BYTES]


def test_signed_message_is_accepted_once_then_replays_and_reorders_refused() -> None:
    signer, verifier = Signer(KEY, 'str', counter=100), _verifier()
    first = signer.sign('aileron_command', CONTENT)
    second = signer.sign('aileron_command', CONTENT)
    check = verifier.check
    assert check(sender='str', counter=second[0], tag=second[1], content=CONTENT) is None
    assert check(sender='str', counter=second[0], tag=second[1], content=CONTENT) is Refusal.REPLAY
    assert check(sender='str', counter=first[0], tag=first[1], content=CONTENT) is Refusal.REPLAY
    assert verifier.accepted == 1 and verifier.refused_total == 2


@pytest.mark.parametrize(
    ('sender', 'key', 'content', 'channel', 'refusal'),
    [
        (
            'str',
            KEY,
            canonical_bytes((8, 0.05, True, 'aileron')),
            'aileron_command',
            Refusal.BAD_TAG,
        ),
        ('str', OTHER, CONTENT, 'aileron_command', Refusal.BAD_TAG),
        ('str', KEY, CONTENT, 'stores_release', Refusal.BAD_TAG),  # a tag of another channel
        ('supervisor', KEY, CONTENT, 'aileron_command', Refusal.NOT_ALLOWED),
    ],
)
def test_altered_forged_or_misrouted_messages_are_refused(
    sender: str, key: bytes, content: bytes, channel: str, refusal: Refusal
) -> None:
    counter, tag = Signer(key, sender).sign(channel, CONTENT)
    assert _verifier().check(sender=sender, counter=counter, tag=tag, content=content) is refusal


def test_missing_tag_is_refused_and_counted_by_sender() -> None:
    verifier = _verifier()
    assert verifier.check(sender='', counter=0, tag=bytes(16), content=CONTENT) is Refusal.MISSING
    assert verifier.refused[Refusal.MISSING, ''] == 1


def test_forged_high_counter_does_not_move_the_window() -> None:
    signer, verifier = Signer(KEY, 'str', counter=10), _verifier()
    assert verifier.check(sender='str', counter=2**63, tag=bytes(range(1, 17)), content=CONTENT)
    counter, tag = signer.sign('aileron_command', CONTENT)
    assert verifier.check(sender='str', counter=counter, tag=tag, content=CONTENT) is None


def test_canonical_bytes_are_unambiguous() -> None:
    assert canonical_bytes(('ab', 'c')) != canonical_bytes(('a', 'bc'))
    assert canonical_bytes((1,)) != canonical_bytes((True,)) != canonical_bytes((1.0,))
    assert canonical_bytes((0.0,)) != canonical_bytes((-0.0,))
    assert canonical_bytes(([1, 2], 3)) != canonical_bytes(([1], 2, 3))


def test_keystore_round_trip_and_permission_checks(tmp_path: Path) -> None:
    store = tmp_path / 'keys'
    write_keystore(store, ('str', 'plant'))
    keys = load_keys(store, ('str', 'plant'))
    assert len(keys['str']) == 32 and keys['str'] != keys['plant']
    (store / 'str.key').chmod(0o644)
    with pytest.raises(KeystoreError, match='accessible by others'):
        load_key(store / 'str.key')
    (store / 'str.key').chmod(0o600)
    store.chmod(0o755)
    with pytest.raises(KeystoreError, match='accessible by others'):
        load_key(store / 'str.key')
    store.chmod(0o700)
    with pytest.raises(KeystoreError, match='does not exist'):
        load_key(store / 'operator.key')
