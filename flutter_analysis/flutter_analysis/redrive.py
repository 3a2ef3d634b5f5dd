"""Re-drive: feed a bag's recorded sensor stream through the STR core offline.

The regulator is built from the recorded STR parameters (``params/str.yaml`` over the node
defaults), optionally overridden (``--set lambda_prime=0.3``). It is driven as the STR node
drives it (:class:`.str_sequence.NodeSequence`), message by message in bag order:

* each sensor sample goes through the node's sequence rule before its step: a stale one (a
  duplicate, a late sample, a replay) is dropped and counted, a forward gap or a plant
  restart is a discontinuity of the core (``flutter_core.sample_sequence``);
* each ``PlantStatus`` that reports a held command goes to ``correct_applied`` where it
  comes between the samples, or waits for its sample, as in the node.

Bag order is log time: the order in which the recorder received the messages. The node's
order is not recorded; where a status and a sample race (a real-time run), the re-drive
takes the recorder's order for the STR's. In a lockstep run the status of a miss follows the
sample it names, in both.

The recorded commands say which samples the STR answered: a sample it did not answer and
the rule does not drop (lost on the way to the STR, or before it subscribed) is skipped, so
the next one is a gap, as it was for the node. A non-finite or implausible sample it answered
is fed as recorded, and the core gates it again. The recorded mode of each answer is set
before its step (so mode switches happen where they did); the stores-release beta schedule
starts before the step where the recorded ``StrState.samples_since_release`` restarts
(``bagdata.release_restarts``): the STR node starts it there in both of its cases, and
publishes ``p = 0`` when the release was applied at its effective sample
(``StoresReleaseEvent.sample_index``, the lockstep case) or ``p = 1`` when the event came late
and was applied between two samples. Answers are compared one by one, in order, so a plant
restart (the sequence back to 0) is compared too. Without overrides the commands and
estimates must match the recording to ``tolerance`` (relative to ``max(1, |recorded|)``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import yaml

from flutter_core.errors import FlutterCoreError
from flutter_core.sample_sequence import SequenceEvent
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator

from .bagdata import load_run, release_restarts
from .errors import AnalysisError, RedriveMismatchError
from .str_sequence import NodeSequence, SequenceCounts
from .strparams import CONFIG_PARAMETERS, config_from_parameters, parse_mode

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from .bagdata import ControlStream, RunData

__all__ = ['RedriveResult', 'SignalDiff', 'check_reproduces', 'main', 'parse_override', 'redrive']

DEFAULT_TOLERANCE = 1e-9
_NO_EVENTS = SequenceCounts(0, 0, 0, 0, 0)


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
    sequence: SequenceCounts = _NO_EVENTS
    recorded_rejected: int = 0  # the STR's own count of stale samples (StrState)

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
            'sequence': {**self.sequence._asdict(), 'recorded_rejected': self.recorded_rejected},
            'matches': self.matches,
            'diffs': [
                {
                    k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                    for k, v in asdict(d).items()
                }
                for d in self.diffs
            ],
        }

    def _sequence_line(self) -> str:
        q = self.sequence
        return (
            f'Sequence rule: {q.sequence_gaps} gaps ({q.lost_samples} samples lost), '
            f'{q.rejected_samples} stale samples dropped (the STR counted '
            f'{self.recorded_rejected}), {q.plant_restarts} plant restarts, '
            f'{q.held_commands} held commands put into the regressor'
        )

    def to_markdown(self) -> str:
        """Table of the differences."""
        over = ', '.join(f'{k}={v}' for k, v in self.overrides.items()) or 'none'
        lines = [
            f'Re-drive of `{self.run}`: {self.samples_fed} samples fed, '
            f'{self.samples_dropped} skipped (not answered by the STR); overrides: {over}; '
            f'{self.throughput:.0f} samples/s',
            '',
            self._sequence_line(),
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


def _epochs(sequence: NDArray[np.int64]) -> NDArray[np.int64]:
    """Plant run of each answer: the STR's answers rise within one, a restart starts the next."""
    if sequence.size == 0:
        return np.zeros(0, dtype=np.int64)
    return np.concatenate(([0], np.cumsum(np.diff(sequence) <= 0))).astype(np.int64)


class _Answers(NamedTuple):
    """What the STR answered, in its order: from the commands, or the states without them."""

    sequence: NDArray[np.int64]
    epoch: NDArray[np.int64]
    mode: list[ControllerMode | None]


def _answers(stream: ControlStream) -> _Answers:
    if stream.command:
        seq, mode = stream.command['sample_sequence'], stream.command['mode']
    elif stream.state:
        seq, mode = stream.state['sample_index'], stream.state['mode']
    else:
        seq = mode = np.zeros(0, dtype=np.int64)
    seq = np.asarray(seq, dtype=np.int64)
    modes = [ControllerMode(int(m)) if m >= 0 else None for m in np.asarray(mode, np.int64)]
    return _Answers(seq, _epochs(seq), modes)


def _release_keys(data: RunData, stream: ControlStream) -> set[tuple[int, int]]:
    """(epoch, sample) of each answer before whose step the beta schedule started."""
    if stream.state:
        seq = np.asarray(stream.state['sample_index'], dtype=np.int64)
        epoch = _epochs(seq)
        ssr = np.asarray(stream.state['samples_since_release'], dtype=np.int64)
        return {(int(epoch[j]), int(seq[j])) for j in release_restarts(ssr)}
    # No STR state: the release's sample (event or plant), before the first step at or after
    # it, as the node applies a pending release.
    return {(0, e.sample) for e in data.events if e.kind == 'stores_release'}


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
    stream = data.stream
    if stream is None or not stream.sensor:
        raise AnalysisError('re-drive needs the sensor stream of a loaded bag')
    answers = _answers(stream)
    forced = 'mode' in overrides
    if not forced and answers.mode:
        start_mode = answers.mode[0] or start_mode
    try:
        ctrl = SelfTuningRegulator(config, mode=start_mode)
    except FlutterCoreError as error:
        raise AnalysisError(f'cannot build the STR: {error}') from error
    rule = NodeSequence(ctrl)
    m = answers.sequence.size
    u_c, u_a = np.full(m, math.nan), np.full(m, math.nan)
    theta, beta = np.full((m, 4), math.nan), np.full(m, math.nan)
    err, ptr = np.full(m, math.nan), np.full(m, math.nan)
    done = np.zeros(m, dtype=bool)
    releases = _release_keys(data, stream)
    pending_release = min((s for e, s in releases if e == 0), default=None)
    release_at_step = bool(stream.state)  # exact keys; else pending from the event's sample
    fed = dropped = 0
    sensor, status = stream.sensor, stream.status
    order = _merged_order(sensor, status)
    sens_seq = np.asarray(sensor['sequence'], dtype=np.int64).tolist()
    y_all = np.asarray(sensor['y'], dtype=float).tolist()
    if status:
        st_index = np.asarray(status['sample_index'], dtype=np.int64).tolist()
        st_holding = np.asarray(status['holding_command'], dtype=bool).tolist()
        st_applied = np.asarray(status['applied_command'], dtype=float).tolist()
    ans_seq, ans_epoch = answers.sequence.tolist(), answers.epoch.tolist()
    k = 0  # the next answer of the STR
    t0 = time.perf_counter()
    for is_status, i in order:
        if is_status:  # the plant's hold, as the node takes it between two samples
            rule.plant_status(st_index[i], holding=st_holding[i], applied=st_applied[i])
            continue
        sequence = sens_seq[i]
        if k >= m or sequence != ans_seq[k]:
            # Not the STR's next answer: stale by the rule (the node dropped and counted it),
            # or a sample the STR never got (lost on the way, or before it subscribed).
            if rule.peek(sequence).accepted:
                dropped += 1
            else:
                rule.admit(sequence)
            continue
        verdict = rule.admit(sequence)
        key = (ans_epoch[k], sequence)
        if not verdict.accepted:  # answered by an STR without the rule: an older bag
            k += 1
            continue
        if verdict.event is SequenceEvent.RESTART:
            pending_release = None  # named the old plant's samples, as the node drops it
        if release_at_step:
            if key in releases:
                ctrl.start_stores_release()
        elif pending_release is not None and sequence >= pending_release:
            ctrl.start_stores_release()
            pending_release = None
        mode = answers.mode[k]
        if not forced and mode is not None and mode is not ctrl.mode:
            ctrl.set_mode(mode)
        fed += 1
        s = ctrl.step(y_all[i])  # a non-finite y is gated again, as the node's core did
        rule.stepped(sequence)
        u_c[k], u_a[k], theta[k] = s.u_commanded, s.u_applied, s.theta
        beta[k], err[k], ptr[k] = s.beta, s.prediction_error, s.p_trace
        done[k] = True
        k += 1
    elapsed = time.perf_counter() - t0
    if k < m:
        raise AnalysisError(
            f'the STR answered sample {ans_seq[k]} (and {m - k - 1} after it), but its sensor '
            'samples are missing from the bag; re-drive needs the complete sensor stream'
        )
    diffs = _diffs(stream, answers, done, tolerance, u_c, u_a, theta, beta, err, ptr)
    one = np.flatnonzero(~done)
    rows = np.asarray(answers.sequence - data.sample[0], dtype=np.int64)
    inside = done & (rows >= 0) & (rows < data.n)
    by_row = []
    for values in (u_c, u_a, theta):  # later plant runs overwrite earlier rows, as RunData
        out = np.full((data.n, *values.shape[1:]), math.nan)
        out[rows[inside]] = values[inside]
        by_row.append(out)
    return RedriveResult(
        run=data.paths.name,
        overrides=overrides,
        tolerance=tolerance,
        samples_fed=fed,
        samples_dropped=dropped,
        answered_mismatch=int(one.size),
        first_answered_mismatch=int(answers.sequence[one[0]]) if one.size else None,
        diffs=tuple(diffs),
        u_commanded=by_row[0],
        u_applied=by_row[1],
        theta=by_row[2],
        elapsed_s=elapsed,
        sequence=rule.counts,
        recorded_rejected=data.rejected_samples,
    )


def _merged_order(
    sensor: dict[str, NDArray[Any]], status: dict[str, NDArray[Any]]
) -> list[tuple[bool, int]]:
    """(is a status, index) of the sensor samples and plant statuses, in bag order."""
    pos = [np.asarray(sensor['position'], dtype=np.int64)]
    kind = [np.zeros(pos[0].size, dtype=bool)]
    if status:
        pos.append(np.asarray(status['position'], dtype=np.int64))
        kind.append(np.ones(pos[1].size, dtype=bool))
    position, is_status = np.concatenate(pos), np.concatenate(kind)
    index = np.concatenate([np.arange(p.size) for p in pos])
    order = np.argsort(position, kind='stable')
    return list(zip(is_status[order].tolist(), index[order].tolist(), strict=True))


def _diffs(
    stream: ControlStream,
    answers: _Answers,
    done: NDArray[np.bool_],
    tolerance: float,
    *redriven: NDArray[np.float64],
) -> list[SignalDiff]:
    """Re-driven minus recorded, answer by answer (commands, then STR states by key)."""
    u_c, u_a, theta, beta, err, ptr = redriven
    diffs = []
    if stream.command:
        cmd = stream.command
        common: dict[str, Any] = {
            'rows': np.flatnonzero(done),
            'samples': answers.sequence,
            'tolerance': tolerance,
        }
        diffs += [
            _diff('u_commanded', u_c, np.asarray(cmd['commanded'], float), **common),
            _diff('u_applied', u_a, np.asarray(cmd['applied'], float), **common),
        ]
    state = stream.state
    if state and np.any(np.isfinite(state['theta'])):
        seq = np.asarray(state['sample_index'], dtype=np.int64)
        keys = zip(answers.epoch.tolist(), answers.sequence.tolist(), strict=True)
        where = {key: k for k, key in enumerate(keys)}
        of_state = np.array(
            [where.get(key, -1) for key in zip(_epochs(seq).tolist(), seq.tolist(), strict=True)],
            dtype=np.int64,
        )
        mine = np.flatnonzero(of_state >= 0)
        mine = mine[done[of_state[mine]]]
        take = np.where(of_state >= 0, of_state, 0)
        common = {'rows': mine, 'samples': seq, 'tolerance': tolerance}
        diffs += [
            _diff('theta', theta[take], np.asarray(state['theta'], float), **common),
            _diff('beta', beta[take], np.asarray(state['beta'], float), **common),
            _diff(
                'prediction_error',
                err[take],
                np.asarray(state['prediction_error'], float),
                **common,
            ),
            _diff('p_trace', ptr[take], np.asarray(state['p_trace'], float), **common),
        ]
    return diffs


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
