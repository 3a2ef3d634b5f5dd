"""Signing and checking the graph's control messages: the nodes' side of authentication.

The crypto and the replay rule are in :mod:`flutter_node_common.authentication` (ROS-free).
This module turns a generated message into the values the tag covers (every field but
``auth``, nested messages included) and fills or reads its ``auth`` field
(``flutter_msgs/Authentication``). A node with no keystore is unsecured: it signs nothing and
accepts everything, as the graph did before (a node started by hand); the runner starts the
graph secured.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from flutter_node_common.authentication import (
    ALLOWED_SENDERS,
    Refusal,
    Signer,
    Verifier,
    canonical_bytes,
    load_keys,
)
from flutter_node_common.parameters import declare

if TYPE_CHECKING:
    from collections.abc import Iterable

    from rclpy.node import Node

__all__ = [
    'COUNTER_FLOOR_PARAMETER',
    'KEYSTORE_PARAMETER',
    'ControlAuth',
    'content_of',
    'declare_counter_floor',
    'declare_keystore',
]

KEYSTORE_PARAMETER = 'keystore'
COUNTER_FLOOR_PARAMETER = 'auth_counter_floor'
_AUTH_FIELD = 'auth'


def _value(value: Any) -> Any:
    if hasattr(value, 'get_fields_and_field_types'):
        return _fields(value)
    if isinstance(value, bool | int | float | str | bytes):
        return value
    if hasattr(value, 'tolist'):  # numpy scalars and fixed-size arrays
        return value.tolist()
    return [_value(item) for item in value]  # array.array and sequences


def _fields(msg: Any) -> list[Any]:
    return [
        _value(getattr(msg, name))
        for name in msg.get_fields_and_field_types()
        if name != _AUTH_FIELD
    ]


def content_of(msg: Any) -> bytes:
    """The bytes a tag covers: every field of ``msg`` except its ``auth``."""
    return canonical_bytes(_fields(msg))


def declare_keystore(node: Node) -> Path | None:
    """Declare the read-only keystore parameter; its folder, or ``None`` (unsecured)."""
    value = declare(
        node,
        KEYSTORE_PARAMETER,
        '',
        'Keystore folder of a secured run (owner-only, one <identity>.key each; the runner '
        'makes one per run); empty = unsecured: control messages are neither signed nor checked',
        read_only=True,
    )
    return Path(value) if value else None


def declare_counter_floor(node: Node) -> int:
    """Declare the read-only counter floor (the runner sets the run's start time)."""
    return int(
        declare(
            node,
            COUNTER_FLOOR_PARAMETER,
            -1,
            'Counters at or below this are refused as replays from the first message on [us]; '
            'the runner sets the run\'s start time, so messages recorded in an earlier run with '
            'the same keystore are refused; -1 = no floor',
            read_only=True,
        )
    )


class ControlAuth:
    """One node's signer and its verifiers, one per channel it receives.

    ``identity`` signs what the node sends; ``receives`` names the channels it checks, with
    the keys of the senders :data:`ALLOWED_SENDERS` allows on them. Raises
    :class:`~flutter_node_common.authentication.KeystoreError` for a missing or too open key.
    """

    def __init__(
        self,
        identity: str,
        keystore: Path | None,
        receives: Iterable[str],
        *,
        counter_floor: int = -1,
    ) -> None:
        self.identity = identity
        self.secured = keystore is not None
        receives = tuple(receives)
        self._signer: Signer | None = None
        self.verifiers: dict[str, Verifier] = {}
        if keystore is None:
            return
        senders = {s for channel in receives for s in ALLOWED_SENDERS[channel]}
        keys = load_keys(keystore, sorted({identity, *senders}))
        self._signer = Signer(keys[identity], identity)
        for channel in receives:
            allowed = {s: keys[s] for s in ALLOWED_SENDERS[channel]}
            self.verifiers[channel] = Verifier(channel=channel, keys=allowed, floor=counter_floor)

    def sign(self, channel: str, msg: Any) -> Any:
        """Fill ``msg.auth`` for ``channel`` (unsecured: leave it empty); return ``msg``."""
        if self._signer is not None:
            counter, tag = self._signer.sign(channel, content_of(msg))
            msg.auth.sender = self.identity
            msg.auth.counter = counter
            msg.auth.tag = list(tag)
        return msg

    def check(self, channel: str, msg: Any) -> Refusal | None:
        """``None`` if ``msg`` may be acted on (always, unsecured), else why it is refused."""
        verifier = self.verifiers.get(channel)
        if verifier is None:
            return None
        return verifier.check(
            sender=msg.auth.sender,
            counter=int(msg.auth.counter),
            tag=bytes(msg.auth.tag),
            content=content_of(msg),
        )

    def refused_total(self) -> int:
        """Messages refused on every channel so far."""
        return sum(v.refused_total for v in self.verifiers.values())

    def describe_refused(self) -> str:
        """The refusals so far, by channel, reason and claimed sender (for logs and diagnostics)."""
        parts = [
            f'{channel}: {count} {refusal.value} from {sender or "(none)"!r}'
            for channel, verifier in self.verifiers.items()
            for (refusal, sender), count in sorted(
                verifier.refused.items(), key=lambda item: item[0][0].value
            )
        ]
        return '; '.join(parts) or 'none'
