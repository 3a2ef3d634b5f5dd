"""Re-drive: feed a bag's recorded sensor stream through the STR core offline.

The regulator is built from the recorded STR parameters (``params/str.yaml`` over the node
defaults), optionally overridden (``--set lambda_prime=0.3``). The recorded mode of each
answered sample is set before that sample (so mode switches happen where they did), the
stores-release beta schedule starts before the sample where the recorded
``StrState.samples_since_release`` restarts (``bagdata.release_restarts``). Samples the STR
did not answer (lost before it, or dropped as duplicates) are skipped; a non-finite or
implausible sample it answered is fed as recorded, and the core gates it again. The STR node
starts the schedule before the step of that sample in both of its cases, and publishes there
``p = 0`` when the release was applied at its effective sample
(``StoresReleaseEvent.sample_index``, the lockstep case) or ``p = 1`` when the event came late
and was applied between two samples. Without
overrides the commands and estimates must match the recording to ``tolerance`` (relative to
``max(1, |recorded|)``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from flutter_core.errors import FlutterCoreError
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator

from .bagdata import load_run
from .errors import AnalysisError, RedriveMismatchError
from .strparams import CONFIG_PARAMETERS, config_from_parameters, parse_mode

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from .bagdata import RunData

__all__ = ['RedriveResult', 'SignalDiff', 'check_reproduces', 'main', 'parse_override', 'redrive']

DEFAULT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class SignalDiff:
    """Difference re-driven minus recorded of one signal over the samples both answered."""

    name: str
    compared: int
    max_abs: float
    rms: float
    first_differing_sample: int | None


@dataclass(frozen=True)
class RedriveResult:
    """Outcome of :func:`redrive`."""

    run: str
    overrides: dict[str, Any]
    tolerance: float
    samples_fed: int
    samples_dropped: int
    answered_mismatch: int
    first_answered_mismatch: int | None
    diffs: tuple[SignalDiff, ...]
    u_commanded: NDArray[np.float64]
    u_applied: NDArray[np.float64]
    theta: NDArray[np.float64]
    elapsed_s: float

    @property
    def matches(self) -> bool:
        """True if every signal agrees within the tolerance and the same samples were answered."""
        return self.answered_mismatch == 0 and all(
            d.first_differing_sample is None for d in self.diffs
        )

    @property
    def throughput(self) -> float:
        """Samples per second of the re-drive loop."""
        return self.samples_fed / self.elapsed_s if self.elapsed_s > 0 else math.inf

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (without the arrays)."""
        return {
            'run': self.run,
            'overrides': self.overrides,
            'tolerance': self.tolerance,
            'samples_fed': self.samples_fed,
            'samples_dropped': self.samples_dropped,
            'answered_mismatch': self.answered_mismatch,
            'first_answered_mismatch': self.first_answered_mismatch,
            'matches': self.matches,
            'diffs': [
                {
                    k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                    for k, v in asdict(d).items()
                }
                for d in self.diffs
            ],
        }

    def to_markdown(self) -> str:
        """Table of the differences."""
        over = ', '.join(f'{k}={v}' for k, v in self.overrides.items()) or 'none'
        lines = [
            f'Re-drive of `{self.run}`: {self.samples_fed} samples fed, '
            f'{self.samples_dropped} skipped (not answered by the STR); overrides: {over}; '
            f'{self.throughput:.0f} samples/s',
            '',
            '| signal | compared | max abs diff | rms diff | first differing sample |',
            '|---|---|---|---|---|',
        ]
        for d in self.diffs:
            first = '-' if d.first_differing_sample is None else str(d.first_differing_sample)
            lines.append(f'| {d.name} | {d.compared} | {d.max_abs:.3g} | {d.rms:.3g} | {first} |')
        if self.answered_mismatch:
            lines.append(
                f'\n{self.answered_mismatch} samples answered by only one of the two '
                f'(first: {self.first_answered_mismatch})'
            )
        verdict = 'MATCH' if self.matches else 'DIFFER'
        lines.append(
            f'\nresult: {verdict} (tolerance {self.tolerance:g} relative to max(1, |recorded|))'
        )
        return '\n'.join(lines) + '\n'


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` with a YAML value (``theta0=[1,2,3,4]``, ``trace_limit=0``)."""
    key, sep, value = text.partition('=')
    key = key.strip()
    if not sep or not key:
        raise AnalysisError(f'expected KEY=VALUE, got {text!r}')
    allowed = (*CONFIG_PARAMETERS, 'mode')
    if key not in allowed:
        raise AnalysisError(f'unknown STR parameter {key!r}; one of {", ".join(allowed)}')
    try:
        return key, yaml.safe_load(value)
    except yaml.YAMLError as error:
        raise AnalysisError(f'bad value for {key}: {error}') from error


def _diff(
    name: str,
    redriven: NDArray[np.float64],
    recorded: NDArray[np.float64],
    *,
    rows: NDArray[np.int64],
    samples: NDArray[np.int64],
    tolerance: float,
) -> SignalDiff:
    a, b = redriven[rows], recorded[rows]
    if a.ndim > 1:
        a, b = a.reshape(a.shape[0], -1), b.reshape(b.shape[0], -1)
        d = np.abs(a - b)
        scale = np.maximum(1.0, np.abs(b))
        bad = np.any(~(d <= tolerance * scale), axis=1)
        d_row = d.max(axis=1)
    else:
        d_row = np.abs(a - b)
        bad = ~(d_row <= tolerance * np.maximum(1.0, np.abs(b)))
    first = int(samples[rows[np.argmax(bad)]]) if np.any(bad) else None
    if rows.size == 0:
        return SignalDiff(name, 0, 0.0, 0.0, None)
    d_all = np.abs(a - b)
    return SignalDiff(
        name, int(rows.size), float(np.nanmax(d_row)), float(np.sqrt(np.nanmean(d_all**2))), first
    )


def redrive(
    data: RunData,
    *,
    overrides: dict[str, Any] | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> RedriveResult:
    """Re-run the STR on ``data``'s sensor stream (see the module docstring).

    An override of ``mode`` forces that mode for the whole run instead of the recorded modes.

    Raises
    ------
    AnalysisError
        Invalid parameters, or sensor samples the STR processed are missing from the bag.
    """
    overrides = dict(overrides or {})
    params = {**data.str_parameters, **overrides}
    try:
        config = config_from_parameters(params)
        start_mode = parse_mode(params['mode'])
    except (FlutterCoreError, ValueError, TypeError, KeyError) as error:
        raise AnalysisError(f'invalid STR parameters: {error}') from error
    answered = data.answered
    missing = answered & ~data.recorded
    if np.any(missing):
        first = int(data.sample[np.argmax(missing)])
        raise AnalysisError(
            f'{int(missing.sum())} sensor samples the STR processed are missing from the bag '
            f'(first: {first}); re-drive needs the complete sensor stream'
        )
    forced = 'mode' in overrides
    rec_modes = [ControllerMode(int(m)) if m >= 0 else None for m in data.mode]
    first_rows = np.flatnonzero(answered)
    if not forced and first_rows.size:
        start_mode = rec_modes[int(first_rows[0])] or start_mode
    try:
        ctrl = SelfTuningRegulator(config, mode=start_mode)
    except FlutterCoreError as error:
        raise AnalysisError(f'cannot build the STR: {error}') from error
    n = data.n
    u_c, u_a = np.full(n, math.nan), np.full(n, math.nan)
    theta, beta = np.full((n, 4), math.nan), np.full(n, math.nan)
    err, ptr = np.full(n, math.nan), np.full(n, math.nan)
    done = np.zeros(n, dtype=bool)
    releases = {data.row(e.sample) for e in data.events if e.kind == 'stores_release'}
    fed = dropped = 0
    y_all, recorded = data.y.tolist(), data.recorded.tolist()
    answered_list = answered.tolist()
    t0 = time.perf_counter()
    for r in range(n):
        if not recorded[r]:
            continue
        if r in releases:
            ctrl.start_stores_release()
        mode = rec_modes[r]
        if not forced and mode is not None and mode is not ctrl.mode:
            ctrl.set_mode(mode)
        if not answered_list[r]:  # the STR never stepped on it (lost on the way, or a replay)
            dropped += 1
            continue
        fed += 1
        s = ctrl.step(y_all[r])  # a non-finite y is gated again, as the node's core did
        u_c[r], u_a[r], theta[r] = s.u_commanded, s.u_applied, s.theta
        beta[r], err[r], ptr[r] = s.beta, s.prediction_error, s.p_trace
        done[r] = True
    elapsed = time.perf_counter() - t0
    both = np.flatnonzero(done & answered)
    one = np.flatnonzero(done != answered)
    common: dict[str, Any] = {'rows': both, 'samples': data.sample, 'tolerance': tolerance}
    diffs = [
        _diff('u_commanded', u_c, data.u_commanded, **common),
        _diff('u_applied', u_a, data.u_applied, **common),
    ]
    if np.any(np.isfinite(data.theta)):
        diffs += [
            _diff('theta', theta, data.theta, **common),
            _diff('beta', beta, data.beta, **common),
            _diff('prediction_error', err, data.prediction_error, **common),
            _diff('p_trace', ptr, data.p_trace, **common),
        ]
    return RedriveResult(
        run=data.paths.name,
        overrides=overrides,
        tolerance=tolerance,
        samples_fed=fed,
        samples_dropped=dropped,
        answered_mismatch=int(one.size),
        first_answered_mismatch=int(data.sample[one[0]]) if one.size else None,
        diffs=tuple(diffs),
        u_commanded=u_c,
        u_applied=u_a,
        theta=theta,
        elapsed_s=elapsed,
    )


def main(argv: list[str] | None = None) -> int:
    """``redrive RUN [--set k=v ...]``: 0 ok, 1 mismatch without overrides, 2 bad input."""
    parser = argparse.ArgumentParser(
        prog='redrive',
        description="Feed a run's recorded sensor stream through the STR core and compare.",
    )
    parser.add_argument('run', type=Path, help='run folder or rosbag2 bag folder')
    parser.add_argument(
        '--set',
        dest='overrides',
        action='append',
        default=[],
        metavar='KEY=VALUE',
        help='override an STR parameter (repeatable)',
    )
    parser.add_argument(
        '--tolerance',
        type=float,
        default=DEFAULT_TOLERANCE,
        help='relative match tolerance (default 1e-9)',
    )
    parser.add_argument('--json', action='store_true', help='print the result as JSON')
    args = parser.parse_args(argv)
    try:
        overrides = dict(parse_override(text) for text in args.overrides)
        result = redrive(load_run(args.run), overrides=overrides, tolerance=args.tolerance)
    except AnalysisError as error:
        print(f'redrive: error: {error}', file=sys.stderr)
        return 2
    print(json.dumps(result.to_dict(), indent=2) if args.json else result.to_markdown())
    if not overrides and not result.matches:
        print('redrive: error: the re-drive does not reproduce the recording', file=sys.stderr)
        return 1
    return 0


def check_reproduces(data: RunData, *, tolerance: float = DEFAULT_TOLERANCE) -> RedriveResult:
    """Re-drive without overrides; raise :class:`RedriveMismatchError` if it differs."""
    result = redrive(data, tolerance=tolerance)
    if not result.matches:
        raise RedriveMismatchError(result.to_markdown())
    return result


if __name__ == '__main__':
    raise SystemExit(main())
