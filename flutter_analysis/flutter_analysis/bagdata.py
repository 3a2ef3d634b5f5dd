"""Load a run's bag into aligned numpy arrays indexed by sample.

Every array of :class:`RunData` has one row per sensor sample index ``t`` (the
``ModalSensorSample.sequence``) from the first to the last index seen on the sensor, command
or STR-state topic. Where a topic has no message for a sample the row holds NaN (floats),
``-1`` (modes, stores) or ``False`` (flags). Flight-condition fields are forward-filled from
the ``sample_index`` of each ``FlightCondition`` message (and back-filled before the first).

The full-order plant's ``StructuralState`` (pitch, plunge, flap, gust) is in
:attr:`RunData.structure` when the bag has it (``None`` otherwise, e.g. the reduced model).

Rows by sample cannot hold a sample seen twice (a duplicate: the last one is kept) or a plant
restart (the restarted plant's samples overwrite the first plant's). :attr:`RunData.stream`
keeps the control messages as they come in the bag, for the re-drive.

Topics are found by message type, so any namespace works.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError
from rosbags.serde import SerdeError

from flutter_core.str_parameters import MODE_NAMES as PARAMETER_MODE_NAMES
from flutter_recorder.bagfiles import DAMAGED_FILE_ERRORS
from flutter_recorder.loss import SequenceGap
from flutter_recorder.typestore import build_typestore

from ._cdr import decode_columns
from .errors import AnalysisError
from .runfolder import RunPaths, locate_run
from .strparams import load_parameters_file

if TYPE_CHECKING:
    from numpy.typing import NDArray
    from rosbags.typesys.store import Typestore

__all__ = [
    'MODE_LABELS',
    'STRUCTURE_FIELDS',
    'ControlStream',
    'Event',
    'RunData',
    'SequenceGap',
    'StructuralData',
    'load_run',
    'release_restarts',
]

SENSOR = 'flutter_msgs/msg/ModalSensorSample'
COMMAND = 'flutter_msgs/msg/AileronCommand'
STATE = 'flutter_msgs/msg/StrState'
CONDITION = 'flutter_msgs/msg/FlightCondition'
STATUS = 'flutter_msgs/msg/PlantStatus'
RELEASE = 'flutter_msgs/msg/StoresReleaseEvent'
SUPERVISOR = 'flutter_msgs/msg/SupervisorEvent'
STRUCTURE = 'flutter_msgs/msg/StructuralState'
_WANTED = (SENSOR, COMMAND, STATE, CONDITION, STATUS, RELEASE, SUPERVISOR, STRUCTURE)

#: Label of each ``AileronCommand.mode`` / ``StrState.mode`` value (the values of
#: ``flutter_core.selftuner.ControllerMode``): the STR's ``mode`` parameter value that selects
#: it (``flutter_core.str_parameters.MODE_NAMES``), with a space for the underscore.
MODE_LABELS: dict[int, str] = {
    mode.value: name.replace('_', ' ') for name, mode in PARAMETER_MODE_NAMES.items()
}
_DEFAULT_DT = 0.01
_NO_STATE = -2


class Event(NamedTuple):
    """Something that happened before sample ``sample`` was processed."""

    sample: int
    kind: str  # 'mode_switch' or 'stores_release'
    detail: str


class StructuralData(NamedTuple):
    """``StructuralState`` by sample row (NaN where a sample has no message)."""

    pitch_angle: NDArray[np.float64]  # theta [rad], nose up
    pitch_rate: NDArray[np.float64]  # [rad/s]
    plunge: NDArray[np.float64]  # h [m], down
    plunge_rate: NDArray[np.float64]  # [m/s], down
    flap_deflection: NDArray[np.float64]  # beta after the actuator [rad], trailing edge down
    gust_velocity: NDArray[np.float64]  # w_g [m/s], up


STRUCTURE_FIELDS: tuple[str, ...] = StructuralData._fields


class ControlStream(NamedTuple):
    """The control loop's messages in bag order, one column dict per type.

    Each dict holds the decoded fields (``'sequence'``, ``'y'``; ``'sample_sequence'``,
    ``'commanded'``, ...) of every message of its type, in bag order, and ``'position'``: the
    message's place among all four types. Bag order is log time, ties in the order written:
    the order in which the recorder received them, the best record of the order in which the
    STR received them (``redrive``). An empty dict: no message of that type.
    """

    sensor: dict[str, NDArray[Any]]  # ModalSensorSample
    command: dict[str, NDArray[Any]]  # AileronCommand
    state: dict[str, NDArray[Any]]  # StrState
    status: dict[str, NDArray[Any]]  # PlantStatus


@dataclass(frozen=True)
class RunData:
    """A run as aligned arrays (see the module docstring for missing-data conventions).

    Attributes
    ----------
    sample : ndarray of int
        Sample index ``t`` of each row.
    t : ndarray
        ``t * dt`` [s].
    y : ndarray
        Combined modal sensor output [g].
    recorded : ndarray of bool
        Rows with a sensor sample in the bag (``y`` may still be non-finite there).
    u_commanded, u_applied : ndarray
        Aileron command before / after the actuator limit [rad].
    saturated : ndarray of bool
    mode : ndarray of int
        Controller mode of the command (0 open loop, 1 fixed gain, 2 adaptive; -1 none).
    theta : ndarray, shape (n, 4)
        STR estimate ``[f0, f1, g1/g0_bar, g2/g0_bar]`` after the step.
    beta, p_trace, prediction_error : ndarray
        STR forgetting factor, ``trace(P)`` and prediction error.
    adapting : ndarray of bool
        Whether the RLS update ran.
    samples_since_release : ndarray of int
        The STR's ``p`` of the beta schedule (-1: no release, or no state).
    speed_ratio : ndarray
        ``V/Vf``.
    stores : ndarray of int
        0 carried, 1 released, -1 unknown.
    a, b : ndarray, shape (n, 2)
        True plant ``[a1, a2]``, ``[b0, b1]``.
    gust_intensity, sensor_noise_intensity : ndarray
        Continuous noise intensities ``V``, ``W``.
    dt : float
        Sample time [s].
    events : tuple of Event
        Mode switches and stores releases, by sample.
    sequence_gaps : tuple of SequenceGap
        Sensor samples missing from the bag (``flutter_recorder.loss.SequenceGap``, the class
        the recorder's loss report uses).
    deadline_misses, late_commands, rejected_samples : int
        Plant-side deadline misses and late commands, STR-side dropped (duplicate or
        out-of-order) samples (final counts).
    gated_samples, str_fallbacks : int
        Samples the STR's plausibility gate replaced by its prediction, and the health
        monitor's fallbacks (final counts; 0 for bags from before these fields).
    str_parameters : dict
        STR node parameters (``params/str.yaml`` over the node defaults).
    str_parameters_file : Path or None
        The file they came from (``None``: defaults only).
    paths : RunPaths
        Where the run lives.
    structure : StructuralData or None
        The full-order plant's structural state (``None``: no ``StructuralState`` recorded).
    stream : ControlStream or None
        Sensor, command, STR-state and plant-status messages in bag order (``None``: built
        by hand, not loaded).
    """

    sample: NDArray[np.int64]
    t: NDArray[np.float64]
    y: NDArray[np.float64]
    recorded: NDArray[np.bool_]
    u_commanded: NDArray[np.float64]
    u_applied: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    mode: NDArray[np.int64]
    theta: NDArray[np.float64]
    beta: NDArray[np.float64]
    p_trace: NDArray[np.float64]
    prediction_error: NDArray[np.float64]
    adapting: NDArray[np.bool_]
    samples_since_release: NDArray[np.int64]
    speed_ratio: NDArray[np.float64]
    stores: NDArray[np.int64]
    a: NDArray[np.float64]
    b: NDArray[np.float64]
    gust_intensity: NDArray[np.float64]
    sensor_noise_intensity: NDArray[np.float64]
    dt: float
    events: tuple[Event, ...]
    sequence_gaps: tuple[SequenceGap, ...]
    deadline_misses: int
    late_commands: int
    rejected_samples: int
    str_parameters: dict[str, Any]
    str_parameters_file: Path | None
    paths: RunPaths
    structure: StructuralData | None = None
    gated_samples: int = 0
    str_fallbacks: int = 0
    stream: ControlStream | None = None

    @property
    def n(self) -> int:
        """Number of rows."""
        return int(self.sample.size)

    @property
    def answered(self) -> NDArray[np.bool_]:
        """Rows with a recorded command."""
        return self.mode >= 0

    @property
    def mode_switches(self) -> tuple[Event, ...]:
        """Events of kind ``mode_switch``."""
        return tuple(e for e in self.events if e.kind == 'mode_switch')

    @property
    def release_sample(self) -> int | None:
        """Sample of the first stores release (``None``: no release)."""
        releases = [e.sample for e in self.events if e.kind == 'stores_release']
        return releases[0] if releases else None

    @property
    def modes_present(self) -> frozenset[int]:
        """The controller modes that occur."""
        return frozenset(int(m) for m in np.unique(self.mode) if m >= 0)

    def row(self, sample: int) -> int:
        """Row of sample index ``sample``."""
        return int(sample - self.sample[0])


def _columns(store: Typestore, typename: str, raws: list[bytes]) -> dict[str, NDArray[Any]]:
    cols = decode_columns(store, typename, raws)
    if cols is not None:
        return cols
    # Fallback: message-by-message deserialisation (variable layouts).
    out: dict[str, list[Any]] = defaultdict(list)

    def flatten(obj: Any, prefix: str) -> None:
        for name in getattr(obj, '__dataclass_fields__', {}):
            value = getattr(obj, name)
            if isinstance(value, (int, float, bool, np.ndarray, np.generic)):
                out[f'{prefix}{name}'].append(value)
            elif hasattr(value, '__dataclass_fields__'):
                flatten(value, f'{prefix}{name}.')

    for row, raw in enumerate(raws):
        try:
            message = store.deserialize_cdr(raw, typename)
        except SerdeError as error:  # a corrupted payload: the bag is damaged
            raise AnalysisError(
                f'message {row} of {typename} cannot be decoded: {error}'
            ) from error
        flatten(message, '')
    return {k: np.array(v) for k, v in out.items()}


_STREAM = (SENSOR, COMMAND, STATE, STATUS)


def _read(
    bag_dir: Path, store: Typestore
) -> tuple[dict[str, dict[str, NDArray[Any]]], dict[str, list[Any]], int]:
    """Columns of every wanted type, the event messages, and the sensor message count.

    The columns of the :class:`ControlStream` types also hold ``'position'``, each message's
    place among them in bag order.

    Messages are decoded with the schemas stored in the bag (AnyReader's typestore), so older
    bags stay readable when a message gains a field; ``store`` is used only for bags without
    schemas.
    """
    raws: dict[str, list[bytes]] = {t: [] for t in _WANTED}
    positions: dict[str, list[int]] = {t: [] for t in _STREAM}
    try:
        with AnyReader([bag_dir], default_typestore=store) as reader:
            conns = [c for c in reader.connections if c.msgtype in _WANTED]
            position = 0
            for conn, _stamp, raw in reader.messages(connections=conns):
                raws[conn.msgtype].append(raw)
                if conn.msgtype in positions:
                    positions[conn.msgtype].append(position)
                    position += 1
            bag_store = reader.typestore
            columns = {t: _columns(bag_store, t, r) for t, r in raws.items() if r}
            for t, where in positions.items():
                if t in columns:
                    columns[t]['position'] = np.array(where, dtype=np.int64)
            events = {
                t: [bag_store.deserialize_cdr(r, t) for r in raws[t]] for t in (RELEASE, SUPERVISOR)
            }
    except (
        AnyReaderError,
        ReaderError,
        SerdeError,
        OSError,
        ValueError,
        KeyError,
        *DAMAGED_FILE_ERRORS,
    ) as error:
        hint = ''
        if not (bag_dir / 'metadata.yaml').is_file():
            hint = ' (no metadata.yaml: if the recorder was killed, run bag_recover first)'
        raise AnalysisError(f'cannot read bag {bag_dir}: {error}{hint}') from error
    return columns, events, len(raws[SENSOR])


def _fill(n: int, index: NDArray[np.int64], values: NDArray[Any], fill: Any) -> NDArray[Any]:
    shape = (n, *values.shape[1:])
    out = np.full(shape, fill, dtype=np.result_type(values.dtype, np.asarray(fill).dtype))
    ok = (index >= 0) & (index < n)
    out[index[ok]] = values[ok]
    return out


def _forward_fill(n: int, index: NDArray[np.int64], values: NDArray[Any]) -> NDArray[Any]:
    """Value of the last message with ``index <= row`` (the first message before it)."""
    order = np.argsort(index, kind='stable')
    index, values = index[order], values[order]
    pos = np.searchsorted(index, np.arange(n), side='right') - 1
    return values[np.clip(pos, 0, None)]


def _gaps(present: NDArray[np.bool_], first: int) -> tuple[SequenceGap, ...]:
    missing = np.flatnonzero(~present)
    if missing.size == 0:
        return ()
    breaks = np.flatnonzero(np.diff(missing) > 1)
    starts = np.concatenate(([0], breaks + 1))
    ends = np.concatenate((breaks, [missing.size - 1]))
    return tuple(
        SequenceGap(int(missing[s]) + first, int(e - s + 1))
        for s, e in zip(starts, ends, strict=True)
    )


def release_restarts(ssr: NDArray[np.int64]) -> NDArray[np.int64]:
    """Rows where the STR's ``samples_since_release`` restarts (beta schedule started).

    A restart is a row with ``p >= 0`` whose previous answered row had ``p = -1`` or a ``p``
    not smaller. This holds whether the node publishes ``p = 0`` at the release sample (the
    release applied before that step) or ``p = 1`` (applied between samples); in both cases
    ``start_stores_release`` ran just before the step of that row. Rows without STR state
    (``_NO_STATE``) are skipped.
    """
    rows = np.flatnonzero(ssr != _NO_STATE)
    p = ssr[rows]
    prev = np.concatenate(([-1], p[:-1]))
    restart = (p >= 0) & ((prev < 0) | (p <= prev))
    return rows[restart]


def _events(
    *,
    first: int,
    mode: NDArray[np.int64],
    ssr: NDArray[np.int64],
    cond_index: NDArray[np.int64],
    cond_stores: NDArray[np.int64],
    release_msgs: list[Any],
) -> tuple[Event, ...]:
    events: list[Event] = []
    rows = np.flatnonzero(mode >= 0)
    if rows.size:
        m = mode[rows]
        change = np.flatnonzero(np.diff(m) != 0) + 1
        for k in change:
            old, new = MODE_LABELS.get(int(m[k - 1]), '?'), MODE_LABELS.get(int(m[k]), '?')
            events.append(Event(int(rows[k]) + first, 'mode_switch', f'{old} -> {new}'))
    # The STR's view: the schedule's p restarts at the first step after start_stores_release.
    release_rows = release_restarts(ssr)
    if release_rows.size:
        for r in release_rows:
            events.append(Event(int(r) + first, 'stores_release', 'STR beta schedule started'))
    elif release_msgs:
        sample = int(release_msgs[0].sample_index)
        events.append(Event(sample, 'stores_release', 'stores release event'))
    elif cond_stores.size and np.any(cond_stores == 1):
        k = int(np.flatnonzero(cond_stores == 1)[0])
        events.append(Event(int(cond_index[k]), 'stores_release', 'plant: stores released'))
    events.sort(key=lambda e: e.sample)
    return tuple(events)


def load_run(path: Path | str, *, store: Typestore | None = None) -> RunData:
    """Load the run folder or bag folder ``path``.

    Raises
    ------
    AnalysisError
        The path is missing, is not a readable bag, or the bag has no sensor samples.
    """
    paths = locate_run(path)
    try:
        store = build_typestore() if store is None else store
    except Exception as error:
        raise AnalysisError(f'cannot build the message typestore: {error}') from error
    columns, extra, sensor_count = _read(paths.bag_dir, store)
    if not sensor_count:
        raise AnalysisError(f'bag {paths.bag_dir} has no {SENSOR} messages (empty run?)')
    sensor = columns[SENSOR]
    command = columns.get(COMMAND, {})
    state = columns.get(STATE, {})
    cond = columns.get(CONDITION, {})
    status = columns.get(STATUS, {})

    seq = sensor['sequence'].astype(np.int64)
    idx_all = [seq]
    if command:
        idx_all.append(command['sample_sequence'].astype(np.int64))
    if state:
        idx_all.append(state['sample_index'].astype(np.int64))
    first = int(min(i.min() for i in idx_all))
    n = int(max(i.max() for i in idx_all)) - first + 1
    nan = math.nan

    y = _fill(n, seq - first, sensor['y'].astype(float), nan)
    recorded = _fill(n, seq - first, np.ones(seq.size, dtype=bool), False)

    def cmd(name: str, fill: Any) -> NDArray[Any]:
        if not command:
            return np.full(n, fill)
        return _fill(n, command['sample_sequence'].astype(np.int64) - first, command[name], fill)

    def st(name: str, fill: Any, width: int = 0) -> NDArray[Any]:
        if not state:
            return np.full((n, width) if width else n, fill)
        return _fill(n, state['sample_index'].astype(np.int64) - first, state[name], fill)

    mode = cmd('mode', -1).astype(np.int64)
    if not command and state:
        mode = st('mode', -1).astype(np.int64)
    ssr = st('samples_since_release', _NO_STATE).astype(np.int64)  # -2: no state message

    if cond:
        ci = cond['sample_index'].astype(np.int64) - first
        speed = _forward_fill(n, ci, cond['speed_ratio'].astype(float))
        stores = _forward_fill(n, ci, cond['stores'].astype(np.int64))
        a = _forward_fill(n, ci, cond['a'].astype(float))
        b = _forward_fill(n, ci, cond['b'].astype(float))
        gust = _forward_fill(n, ci, cond['gust_intensity'].astype(float))
        wnoise = _forward_fill(n, ci, cond['sensor_noise_intensity'].astype(float))
        dts = cond['dt'].astype(float)
        dt = float(dts[0]) if dts.size and dts[0] > 0 else _DEFAULT_DT
        cond_index, cond_stores = ci + first, cond['stores'].astype(np.int64)
    else:
        speed = np.full(n, nan)
        stores = np.full(n, -1, dtype=np.int64)
        a = np.full((n, 2), nan)
        b = np.full((n, 2), nan)
        gust = np.full(n, nan)
        wnoise = np.full(n, nan)
        dt = _sensor_dt(sensor, seq)
        cond_index = cond_stores = np.zeros(0, dtype=np.int64)

    params_file = paths.str_parameters
    sample = np.arange(n, dtype=np.int64) + first
    return RunData(
        sample=sample,
        t=sample * dt,
        y=y,
        recorded=recorded,
        u_commanded=cmd('commanded', nan).astype(float),
        u_applied=cmd('applied', nan).astype(float),
        saturated=cmd('saturated', False).astype(bool),
        mode=mode,
        theta=st('theta', nan, 4).astype(float) if state else np.full((n, 4), nan),
        beta=st('beta', nan).astype(float),
        p_trace=st('p_trace', nan).astype(float),
        prediction_error=st('prediction_error', nan).astype(float),
        adapting=st('adaptation_enabled', False).astype(bool),
        samples_since_release=np.where(ssr == _NO_STATE, -1, ssr),
        speed_ratio=speed,
        stores=stores,
        a=a,
        b=b,
        gust_intensity=gust,
        sensor_noise_intensity=wnoise,
        dt=dt,
        events=_events(
            first=first,
            mode=mode,
            ssr=ssr,
            cond_index=cond_index,
            cond_stores=cond_stores,
            release_msgs=extra[RELEASE],
        ),
        sequence_gaps=_gaps(recorded, first),
        deadline_misses=int(status['deadline_misses'].max()) if status else 0,
        late_commands=int(status['late_commands'].max()) if status else 0,
        rejected_samples=int(state['rejected_samples'].max()) if state else 0,
        str_parameters=load_parameters_file(params_file),
        str_parameters_file=params_file,
        paths=paths,
        structure=_structure(n, first, columns.get(STRUCTURE, {})),
        gated_samples=_final_count(state, 'gated_samples'),
        str_fallbacks=_final_count(state, 'fallbacks'),
        stream=ControlStream(sensor=sensor, command=command, state=state, status=status),
    )


def _structure(n: int, first: int, cols: dict[str, NDArray[Any]]) -> StructuralData | None:
    if not cols:
        return None
    index = cols['sample_index'].astype(np.int64) - first
    return StructuralData(
        *(_fill(n, index, cols[name].astype(float), math.nan) for name in STRUCTURE_FIELDS)
    )


def _sensor_dt(sensor: dict[str, NDArray[Any]], seq: NDArray[np.int64]) -> float:
    """Sample time from the sensor stamps when no flight condition was recorded."""
    if seq.size < 2 or 'header.stamp.sec' not in sensor:
        return _DEFAULT_DT
    stamp = sensor['header.stamp.sec'] + 1e-9 * sensor['header.stamp.nanosec']
    dseq = np.diff(seq)
    ok = dseq > 0
    if not np.any(ok):
        return _DEFAULT_DT
    dt = float(np.median(np.diff(stamp)[ok] / dseq[ok]))
    return dt if dt > 0 else _DEFAULT_DT


def _final_count(columns: dict[str, Any], name: str) -> int:
    """The last value of a cumulative counter column (0 when absent: an older bag)."""
    values = columns.get(name) if columns else None
    return int(np.max(values)) if values is not None and len(values) else 0
