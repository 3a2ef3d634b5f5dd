"""Fuzz target: the CDR decoders of the analysis and the recorder, fed corrupted payloads.

The input's first byte picks a message type of the graph, the rest is the payload. Decoders:

* ``flutter_analysis.bagdata._columns`` (the columnar fast path of ``_cdr.decode_columns``,
  and its message-by-message fallback), on the payload alone and next to an intact message
  of the same type, as a topic of a bag would hold it;
* ``flutter_recorder.loss.modal_sensor_sequence`` (the recorder's loss accounting), on every
  payload.

Property: the project's documented error (``AnalysisError``; ``InvalidBagError``) or a
correct decode: the same values as rosbags' own deserialiser, the reference, gives for
each message; a payload the reference refuses must not decode.

``python fuzz/fuzz_cdr.py --runs N`` (atheris), ``--plain --runs N`` (seeded mutations).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _fuzzlib import PropertyViolation, main
from rosbags.highlevel import AnyReader
from rosbags.serde import SerdeError

from flutter_analysis.bagdata import _WANTED, _columns
from flutter_analysis.errors import AnalysisError
from flutter_analysis.synth import simulate, write_run
from flutter_recorder.errors import InvalidBagError
from flutter_recorder.loss import modal_sensor_sequence
from flutter_recorder.typestore import build_typestore

SENSOR = 'flutter_msgs/msg/ModalSensorSample'
TYPES: tuple[str, ...] = tuple(sorted(_WANTED))
STORE = build_typestore()
_SAMPLES: dict[str, bytes] = {}


def _load_samples() -> dict[str, bytes]:
    """One intact payload of each type, from a synthetic run's bag (little-endian)."""
    if not _SAMPLES:
        with tempfile.TemporaryDirectory() as tmp:
            run = write_run(Path(tmp) / 'run', simulate(steps=40, release_at=20), store=STORE)
            with AnyReader([run / 'bag'], default_typestore=STORE) as reader:
                for conn, _t, raw in reader.messages():
                    if conn.msgtype in TYPES and conn.msgtype not in _SAMPLES:
                        _SAMPLES[conn.msgtype] = bytes(raw)
    return _SAMPLES


def seeds() -> list[bytes]:
    """Each type's intact payload, little- and big-endian, behind its type byte."""
    out = []
    for index, typename in enumerate(TYPES):
        raw = _load_samples().get(typename)
        if raw is None:
            continue
        out.append(bytes([index]) + raw)
        msg = STORE.deserialize_cdr(raw, typename)
        out.append(bytes([index]) + bytes(STORE.serialize_cdr(msg, typename, little_endian=False)))
    return out


def _flat(obj: Any, prefix: str = '') -> dict[str, Any]:
    """Numeric fields of a deserialised message, by dotted path (as ``_columns`` names them)."""
    out: dict[str, Any] = {}
    for name in getattr(obj, '__dataclass_fields__', {}):
        if name.isupper() or name.startswith('_'):  # constants, __msgtype__
            continue
        value = getattr(obj, name)
        if isinstance(value, (int, float, bool, np.ndarray, np.generic)):
            out[f'{prefix}{name}'] = value
        elif hasattr(value, '__dataclass_fields__'):
            out.update(_flat(value, f'{prefix}{name}.'))
    return out


def _reference(raw: bytes, typename: str) -> dict[str, Any] | None:
    try:
        return _flat(STORE.deserialize_cdr(raw, typename))
    except SerdeError:
        return None


def _only_string_text_bad(raw: bytes, typename: str) -> bool:
    """The reference refuses ``raw`` only for the bytes of a string (not UTF-8).

    The fast path returns no strings and does not decode their text: a damaged ``frame_id``
    text leaves the numeric fields it returns intact, so that is not a wrong decode.
    """
    try:
        STORE.deserialize_cdr(raw, typename)
    except SerdeError as error:
        return isinstance(error.__cause__, UnicodeDecodeError)
    return False


def _same(a: Any, b: Any) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def check_columns(typename: str, raws: list[bytes]) -> None:
    """``_columns`` on ``raws``: AnalysisError, or each column equal to the reference's."""
    refs = [_reference(raw, typename) for raw in raws]
    try:
        cols = _columns(STORE, typename, raws)
    except AnalysisError:
        return
    except Exception as error:
        raise PropertyViolation(f'{typename}: _columns raised {error!r}') from error
    for raw, ref in zip(raws, refs, strict=True):
        if ref is None and not _only_string_text_bad(raw, typename):
            raise PropertyViolation(f'{typename}: decoded a payload the reference refuses')
    for row, ref in enumerate(refs):
        if ref is None:
            continue
        for name, value in ref.items():
            if name not in cols or not _same(cols[name][row], value):
                got = cols[name][row] if name in cols else 'missing'
                raise PropertyViolation(f'{typename}.{name}[{row}]: {got!r}, reference {value!r}')


def check_sequence(raw: bytes) -> None:
    """``modal_sensor_sequence``: InvalidBagError, or the reference's ``sequence``."""
    try:
        sequence = modal_sensor_sequence(raw)
    except InvalidBagError:
        return
    except Exception as error:
        raise PropertyViolation(f'modal_sensor_sequence raised {error!r}') from error
    ref = _reference(raw, SENSOR)
    # It reads only the header and the sequence: a payload the reference refuses for a later
    # field may still give one, but a decodable one must give the right one.
    if ref is not None and sequence != int(ref['sequence']):
        raise PropertyViolation(f'sequence {sequence}, reference {ref["sequence"]}')


def test_one_input(data: bytes) -> None:
    """One atheris input: type byte, then the payload."""
    if not data:
        return
    typename = TYPES[data[0] % len(TYPES)]
    raw = data[1:]
    check_columns(typename, [raw])
    intact = _load_samples().get(typename)
    if intact is not None:
        check_columns(typename, [intact, raw])
    check_sequence(raw)


if __name__ == '__main__':
    sys.exit(main(test_one_input, seeds, name='cdr', prefixes=('flutter_', 'rosbags.serde')))
