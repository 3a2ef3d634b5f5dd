"""Shared parts of the fuzz harnesses: command line, atheris start-up, a seeded plain driver.

Every byte-level harness defines ``test_one_input(data: bytes) -> None``, which raises
:class:`PropertyViolation` (or lets an undocumented exception escape) when the property does
not hold. ``python fuzz/fuzz_<target>.py --runs N`` runs it under atheris (coverage-guided);
``--plain`` runs the same function on ``N`` seeded mutations of the target's seeds without
atheris, which is what the CI smoke tests use (atheris can start only once per process).
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import inspect
import random
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    'PropertyViolation',
    'main',
    'mutate',
    'plain_inputs',
    'run_plain',
]


class PropertyViolation(AssertionError):  # noqa: N818 - reads as what it reports
    """The target broke its property for one input."""


def mutate(rng: random.Random, data: bytes, *, rounds: int = 3) -> bytes:
    """Return ``data`` damaged: bit flips, truncation, overwritten or inserted bytes."""
    buf = bytearray(data)
    for _ in range(rng.randint(1, rounds)):
        op = rng.randrange(6)
        if not buf:
            buf.extend(rng.randbytes(rng.randint(1, 64)))
            continue
        pos = rng.randrange(len(buf))
        if op == 0:  # one bit
            buf[pos] ^= 1 << rng.randrange(8)
        elif op == 1:  # truncation: the half-written case
            del buf[pos:]
        elif op == 2:  # a run of random bytes
            end = min(len(buf), pos + rng.randint(1, 16))
            buf[pos:end] = rng.randbytes(end - pos)
        elif op == 3:
            buf[pos:pos] = rng.randbytes(rng.randint(1, 8))
        elif op == 4:
            del buf[pos : pos + rng.randint(1, 8)]
        else:  # an extreme byte (0x00 / 0xff are the usual length-field killers)
            buf[pos] = rng.choice((0x00, 0xFF, 0x7F, 0x80))
    return bytes(buf)


def plain_inputs(seeds: Sequence[bytes], count: int, seed: int = 0) -> Iterator[bytes]:
    """``count`` inputs: mostly mutated seeds, some pure random bytes and the seeds as they are."""
    rng = random.Random(seed)
    for k in range(count):
        if k < len(seeds):
            yield seeds[k]
        elif rng.random() < 0.1 or not seeds:
            yield rng.randbytes(rng.randint(0, 256))
        else:
            yield mutate(rng, rng.choice(seeds))


def run_plain(
    target: Callable[[bytes], None], seeds: Sequence[bytes], count: int, seed: int = 0
) -> int:
    """Run ``target`` on :func:`plain_inputs`; return the number of inputs run."""
    n = 0
    for data in plain_inputs(seeds, count, seed):
        target(data)
        n += 1
    return n


def _instrument(atheris: Any, prefixes: tuple[str, ...]) -> None:
    """Coverage for the functions of the modules named ``prefixes*`` only.

    ``atheris.instrument_all()`` instruments numpy and everything else loaded too: 4.5 min of
    CPU before the first input. The project's own code and the parsers it calls are enough.
    """
    seen: set[int] = set()
    for module_name, module in list(sys.modules.items()):
        if module is None or not module_name.startswith(prefixes):
            continue
        for obj in list(vars(module).values()):
            funcs = [obj] if inspect.isfunction(obj) else []
            if inspect.isclass(obj) and obj.__module__ == module_name:
                funcs = [f for f in vars(obj).values() if inspect.isfunction(f)]
            for func in funcs:
                if id(func) not in seen and func.__module__ == module_name:
                    seen.add(id(func))
                    with contextlib.suppress(Exception):
                        atheris.instrument_func(func)


def main(
    target: Callable[[bytes], None],
    seeds: Callable[[], Sequence[bytes]],
    argv: Sequence[str] | None = None,
    *,
    name: str,
    prefixes: tuple[str, ...] = ('flutter_',),
) -> int:
    """Command line of a byte-level harness (see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # libFuzzer's own flags (-atheris_runs=, -max_len=, -artifact_prefix=, ...) have one dash.
    atheris_args = [a for a in argv if a.startswith('-') and not a.startswith('--')]
    parser = argparse.ArgumentParser(prog=f'fuzz_{name}.py')
    parser.add_argument('--runs', type=int, default=None, help='inputs to run')
    parser.add_argument('--plain', action='store_true', help='seeded mutations, no atheris')
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args([a for a in argv if a not in atheris_args])
    corpus = list(seeds())
    start = time.monotonic()
    if args.plain:
        n = run_plain(target, corpus, args.runs or 1000, args.seed)
        print(f'fuzz_{name}: {n} inputs, {time.monotonic() - start:.1f} s, no violation')
        return 0
    import atheris  # noqa: PLC0415 - only the coverage-guided mode needs it

    # The seeds are atheris's initial corpus, written to a temporary folder: coverage-guided
    # mutation then starts from real payloads, not from the empty input.
    corpus_dir = Path(tempfile.mkdtemp(prefix=f'fuzz_{name}_'))
    atexit.register(shutil.rmtree, corpus_dir, ignore_errors=True)
    for k, data in enumerate(corpus):
        (corpus_dir / f'seed{k}').write_bytes(data)
    fuzz_argv = [f'fuzz_{name}.py', *atheris_args]
    if args.runs is not None and not any(a.startswith('-atheris_runs') for a in atheris_args):
        fuzz_argv.append(f'-atheris_runs={args.runs}')
    fuzz_argv.append(str(corpus_dir))
    _instrument(atheris, prefixes)
    atheris.Setup(fuzz_argv, target)
    atheris.Fuzz()
    return 0
