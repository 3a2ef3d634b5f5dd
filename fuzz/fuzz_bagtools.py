"""Fuzz target: ``bag_info``, ``bag_recover`` and ``analyze`` on damaged bags.

A real run folder (:mod:`_bags`: a synthetic closed-loop run written by the recorder's writer,
many chunks) is damaged as the input says: the MCAP file truncated (half-written), bytes
flipped or overwritten at an offset, ``metadata.yaml`` damaged or removed. Each tool then runs
as its command line does, in-process. Properties:

* exit status 0, or 2 with a message on stderr; never an exception (a traceback);
* after a successful ``bag_recover`` of a damaged bag, every message of every chunk that
  ends before the first damaged byte is in the recovered bag, unchanged.

Input layout: byte 0 the kind of damage, bytes 1-4 the offset (scaled to the file), the rest
the bytes written there. ``python fuzz/fuzz_bagtools.py --runs N`` (atheris), ``--plain``.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import shutil
import sys
import tempfile
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _bags import ChunkedBag, make_run, read_messages
from _fuzzlib import PropertyViolation, main

from flutter_analysis import cli as analyze_cli
from flutter_recorder import info, recover

_WORK = Path(tempfile.mkdtemp(prefix='fuzz_bagtools_'))
atexit.register(shutil.rmtree, _WORK, ignore_errors=True)
_PRISTINE: ChunkedBag | None = None
#: Recoveries checked, and intact messages found in them: the check must not be vacuous.
STATS: Counter[str] = Counter()
KINDS = ('truncate', 'flip', 'overwrite', 'truncate_no_meta', 'meta_truncate', 'meta_flip')


def pristine() -> ChunkedBag:
    """The undamaged run folder (made once per process)."""
    global _PRISTINE  # noqa: PLW0603 - one bag per process, made on first use
    if _PRISTINE is None:
        _PRISTINE = make_run(_WORK / 'pristine')
    return _PRISTINE


def seeds() -> list[bytes]:
    """A few damages of each kind, spread over the file."""
    return [
        bytes([k]) + int(f * 2**32 - 1).to_bytes(4, 'little') + b'\xff'
        for k in range(len(KINDS))
        for f in (0.1, 0.5, 0.9)
    ]


def _run(tool: object, argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            code = tool.main(argv)  # type: ignore[attr-defined]
        except SystemExit as exit_:  # argparse
            code = exit_.code if isinstance(exit_.code, int) else 1
        except Exception as error:
            raise PropertyViolation(f'{tool.__name__} {argv}: {error!r}') from error  # type: ignore[attr-defined]
    if code not in (0, 2) or (code == 2 and 'error:' not in err.getvalue()):
        raise PropertyViolation(f'{argv}: exit {code}, stderr {err.getvalue()!r}')
    return code, err.getvalue()


def damage(data: bytes) -> tuple[Path, int]:
    """A damaged copy of the run folder and the offset of the first damaged MCAP byte."""
    base = pristine()
    run = _WORK / 'damaged'
    shutil.rmtree(run, ignore_errors=True)
    shutil.copytree(base.run_dir, run)
    bag = run / 'bag'
    mcap = bag / base.mcap.name
    meta = bag / 'metadata.yaml'
    kind = KINDS[data[0] % len(KINDS)] if data else 'truncate'
    frac = int.from_bytes(data[1:5].ljust(4, b'\0'), 'little') / 2**32
    payload = data[5:] or b'\0'
    raw = bytearray(mcap.read_bytes())
    at = int(frac * len(raw))
    first_damaged = len(raw)
    if kind in ('truncate', 'truncate_no_meta'):
        del raw[at:]
        first_damaged = at
        if kind == 'truncate_no_meta':  # a killed recorder: no metadata.yaml
            meta.unlink()
    elif kind == 'flip':
        raw[at % len(raw)] ^= payload[0] or 1
        first_damaged = at % len(raw)
    elif kind == 'overwrite':
        end = min(len(raw), at + len(payload))
        if bytes(raw[at:end]) != payload[: end - at]:
            first_damaged = at
        raw[at:end] = payload[: end - at]
    else:
        text = bytearray(meta.read_bytes())
        pos = int(frac * len(text))
        if kind == 'meta_truncate':
            del text[pos:]
        else:
            text[pos % len(text)] ^= payload[0] or 1
        meta.write_bytes(bytes(text))
    mcap.write_bytes(bytes(raw))
    return run, first_damaged


def test_one_input(data: bytes) -> None:
    """Damage, then ``bag_info``, ``analyze``, ``bag_recover`` (and the intact messages)."""
    run, first_damaged = damage(data)
    bag = run / 'bag'
    _run(info, [str(bag)])
    _run(analyze_cli, [str(run), '--no-figures', '--json'])
    code, _ = _run(recover, [str(bag), '--force'])
    if code != 0:
        return
    intact = Counter(
        m for end, messages in pristine().chunks if end <= first_damaged for m in messages
    )
    mcap = bag / pristine().mcap.name
    try:
        recovered = Counter(read_messages(mcap))
    except Exception as error:
        raise PropertyViolation(f'the recovered bag does not read: {error!r}') from error
    lost = intact - recovered
    STATS['recoveries'] += 1
    STATS['intact_messages_checked'] += sum(intact.values())
    if lost:
        raise PropertyViolation(f'recovery lost {sum(lost.values())} intact messages')
    _run(info, [str(bag)])
    _run(analyze_cli, [str(run), '--no-figures', '--json'])


if __name__ == '__main__':
    sys.exit(
        main(
            test_one_input, seeds, name='bagtools', prefixes=('flutter_', 'mcap', 'rosbags.rosbag2')
        )
    )
