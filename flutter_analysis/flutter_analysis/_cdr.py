"""Columnar decoding of fixed-layout CDR messages with numpy.

The high-rate topics (sensor, command, STR state, clock) carry messages whose only
variable-length part is ``header.frame_id``, constant within a topic. Their CDR layout is then
the same for every message, so all messages of a topic can be viewed at once as a numpy
structured array: about 100 times faster than deserialising message by message. The layout is
computed from the typestore's message definition and the first message's string lengths; it is
used only when every message has the same length and the same string lengths, otherwise the
caller falls back to :meth:`Typestore.deserialize_cdr`.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray
    from rosbags.typesys.store import Typestore

__all__ = ['decode_columns']

_BASE: dict[str, tuple[str, int]] = {
    'bool': ('?', 1),
    'byte': ('u1', 1),
    'char': ('u1', 1),
    'int8': ('i1', 1),
    'uint8': ('u1', 1),
    'int16': ('<i2', 2),
    'uint16': ('<u2', 2),
    'int32': ('<i4', 4),
    'uint32': ('<u4', 4),
    'float32': ('<f4', 4),
    'int64': ('<i8', 8),
    'uint64': ('<u8', 8),
    'float64': ('<f8', 8),
}
_HEADER = 4  # CDR encapsulation header; alignment is relative to the bytes after it
_LITTLE_ENDIAN = (0x00, 0x01)
_MAX_PADDING = 3  # a CDR message may end in padding to its 4-byte alignment


class _UnsupportedLayoutError(Exception):
    """The type has a part whose size varies (sequence, wstring): no fixed layout."""


class _Layout:
    def __init__(self, raw: bytes) -> None:
        self.raw = raw
        self.pos = 0
        self.fields: dict[str, tuple[str, int, int]] = {}  # name -> (dtype, offset, count)
        self.string_lengths: list[tuple[int, int]] = []  # (offset, length)

    def align(self, size: int) -> None:
        self.pos += -self.pos % size

    def base(self, name: str, typ: str, count: int = 1) -> None:
        if typ == 'string':
            if count != 1:
                raise _UnsupportedLayoutError(typ)
            self.align(4)
            offset = _HEADER + self.pos
            if offset + 4 > len(self.raw):
                raise _UnsupportedLayoutError('truncated')
            (length,) = struct.unpack_from('<I', self.raw, offset)
            end = offset + 4 + length - 1  # the NUL terminator, which the length includes
            if length == 0 or end >= len(self.raw) or self.raw[end] != 0:
                raise _UnsupportedLayoutError('string without terminator')
            self.string_lengths.append((offset, length))
            self.pos += 4 + length
            return
        if typ not in _BASE:
            raise _UnsupportedLayoutError(typ)
        fmt, size = _BASE[typ]
        self.align(size)
        self.fields[name] = (fmt, _HEADER + self.pos, count)
        self.pos += size * count


def _walk(store: Typestore, typename: str, prefix: str, layout: _Layout) -> None:
    for fname, (nodetype, desc) in store.get_msgdef(typename).fields:
        name = f'{prefix}{fname}'
        kind = int(nodetype)
        if kind == 1:  # BASE
            layout.base(name, desc[0])
        elif kind == 2:  # NAME: nested message
            _walk(store, desc, f'{name}.', layout)
        elif kind == 3:  # ARRAY of fixed size
            (subtype, subdesc), count = desc
            if int(subtype) != 1:
                raise _UnsupportedLayoutError('array of messages')
            layout.base(name, subdesc[0], count)
        else:
            raise _UnsupportedLayoutError('sequence')


def _dtype(store: Typestore, typename: str, first: bytes) -> tuple[np.dtype, list[str]] | None:
    """Structured dtype of ``first``'s layout and the names of its value fields."""
    if len(first) < _HEADER or tuple(first[:2]) != _LITTLE_ENDIAN:
        return None
    layout = _Layout(first)
    try:
        _walk(store, typename, '', layout)
    except _UnsupportedLayoutError:
        return None
    end = _HEADER + layout.pos
    # Trailing bytes beyond the alignment padding (3 at most) mean a damaged payload: rosbags'
    # deserialiser refuses it, and so must the fast path (found by fuzz/fuzz_cdr.py).
    if not end <= len(first) <= end + _MAX_PADDING:
        return None
    names, formats, offsets = [], [], []
    for name, (fmt, offset, count) in layout.fields.items():
        names.append(name)
        formats.append((fmt, (count,)) if count > 1 else fmt)
        offsets.append(offset)
    # The string lengths, their terminators and the encapsulation header must be the same in
    # every message.
    for k, (offset, length) in enumerate(layout.string_lengths):
        names.append(f'__strlen{k}')
        formats.append('<u4')
        offsets.append(offset)
        names.append(f'__strend{k}')  # the terminator: 0 in every message, as in the first
        formats.append('u1')
        offsets.append(offset + 4 + length - 1)
    names.append('__encapsulation')
    formats.append('<u2')
    offsets.append(0)
    spec = {'names': names, 'formats': formats, 'offsets': offsets, 'itemsize': len(first)}
    return np.dtype(spec), list(layout.fields)


def decode_columns(
    store: Typestore, typename: str, raws: Sequence[bytes]
) -> dict[str, NDArray[Any]] | None:
    """Return ``{field path: column}`` for ``raws`` (``None``: no common fixed layout).

    Field paths are dotted (``header.stamp.sec``); fixed arrays give 2-D columns; strings are
    not returned.
    """
    if not raws:
        return None
    size = len(raws[0])
    if any(len(r) != size for r in raws):
        return None
    found = _dtype(store, typename, raws[0])
    if found is None:
        return None
    dtype, fields = found
    table = np.frombuffer(b''.join(raws), dtype=dtype)
    first = table[:1]
    for name in dtype.names or ():
        if name.startswith('__') and np.any(table[name] != first[name][0]):
            return None
    return {name: np.array(table[name]) for name in fields}
