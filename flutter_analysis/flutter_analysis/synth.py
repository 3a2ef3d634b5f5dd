"""Synthetic run folders from a flutter_core closed-loop simulation (tests and benchmark).

:func:`simulate` steps :class:`~flutter_core.plant.ReducedOrderPlant` and
:class:`~flutter_core.selftuner.SelfTuningRegulator` the way the node graph does in lockstep
(the plant publishes ``y_t``, the STR answers ``u_t``, the plant applies it for ``y_{t+1}``)
and keeps every quantity the nodes would publish. :func:`write_run` writes them as a run
folder (``bag/`` as rosbag2 v9 MCAP with the project's schemas, ``scenario.yaml``,
``params/str.yaml``), so analysis results can be checked against the simulation arrays.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer

from flutter_core.errors import NonFiniteInputError
from flutter_core.flight import FlightCondition, StoresConfiguration
from flutter_core.models import DEFAULT_NOISE, NoiseIntensities
from flutter_core.plant import ReducedOrderPlant
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator, StrConfig
from flutter_recorder.typestore import build_typestore

from .strparams import parameters_from_config

if TYPE_CHECKING:
    from numpy.typing import NDArray
    from rosbags.typesys.store import Typestore

__all__ = ['SimulatedRun', 'simulate', 'write_run']

NS = '/flutter'


@dataclass
class SimulatedRun:
    """Everything the graph would have published, indexed by sample (NaN/-1 where none)."""

    config: StrConfig
    noise: NoiseIntensities
    dt: float
    initial_mode: ControllerMode
    y: NDArray[np.float64]
    u_commanded: NDArray[np.float64]
    u_applied: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    mode: NDArray[np.int64]
    theta: NDArray[np.float64]
    beta: NDArray[np.float64]
    p_trace: NDArray[np.float64]
    p_diagonal: NDArray[np.float64]
    prediction_error: NDArray[np.float64]
    adapting: NDArray[np.bool_]
    samples_since_release: NDArray[np.int64]
    rejected: NDArray[np.int64]
    answered: NDArray[np.bool_]
    speed_ratio: NDArray[np.float64]
    released: NDArray[np.bool_]
    a: NDArray[np.float64]
    b: NDArray[np.float64]
    deadline_misses: NDArray[np.int64]
    switch_sample: int | None = None
    switch_mode: ControllerMode | None = None
    release_sample: int | None = None
    dropped: frozenset[int] = field(default_factory=frozenset)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.y.size)


def simulate(
    *,
    steps: int,
    speed_ratio: float | Callable[[float], float] = 1.3,
    seed: int = 1,
    config: StrConfig | None = None,
    initial_mode: ControllerMode = ControllerMode.FIXED_GAIN,
    switch_at: int | None = None,
    switch_mode: ControllerMode = ControllerMode.ADAPTIVE,
    release_at: int | None = None,
    noise: NoiseIntensities = DEFAULT_NOISE,
    nan_samples: frozenset[int] = frozenset(),
    dt: float = 0.01,
) -> SimulatedRun:
    """Run the closed loop for ``steps`` samples.

    Parameters
    ----------
    speed_ratio : float or callable
        ``V/Vf`` (constant, or a function of time in seconds).
    switch_at, switch_mode : int, ControllerMode
        The STR switches to ``switch_mode`` just before sample ``switch_at``.
    release_at : int
        Stores released at sample ``release_at`` (the semantics of
        ``StoresReleaseEvent.sample_index``): ``y_t`` for ``t >= release_at`` comes from the
        released plant and the STR starts its beta schedule before that sample (its
        ``samples_since_release`` is 0 there).
    nan_samples : set of int
        Samples whose measurement is replaced by NaN: the STR drops them (no command, no
        state), the plant counts a deadline miss and holds the last command.
    """
    cfg = StrConfig() if config is None else config
    speed = speed_ratio if callable(speed_ratio) else (lambda _t, r=float(speed_ratio): r)
    stores = StoresConfiguration.CARRIED
    condition = FlightCondition(speed(0.0), stores)
    plant = ReducedOrderPlant(condition=condition, noise=noise, seed=seed, dt=dt)
    ctrl = SelfTuningRegulator(cfg, mode=initial_mode)
    n = int(steps)
    nan = math.nan
    out: dict[str, Any] = {
        'y': np.full(n, nan),
        'u_commanded': np.full(n, nan),
        'u_applied': np.full(n, nan),
        'saturated': np.zeros(n, dtype=bool),
        'mode': np.full(n, -1, dtype=np.int64),
        'theta': np.full((n, 4), nan),
        'beta': np.full(n, nan),
        'p_trace': np.full(n, nan),
        'p_diagonal': np.full((n, 4), nan),
        'prediction_error': np.full(n, nan),
        'adapting': np.zeros(n, dtype=bool),
        'samples_since_release': np.full(n, -1, dtype=np.int64),
        'rejected': np.zeros(n, dtype=np.int64),
        'answered': np.zeros(n, dtype=bool),
        'speed_ratio': np.full(n, nan),
        'released': np.zeros(n, dtype=bool),
        'a': np.full((n, 2), nan),
        'b': np.full((n, 2), nan),
        'deadline_misses': np.zeros(n, dtype=np.int64),
    }
    rejected = misses = 0
    since_release = -1
    u_hold = 0.0
    for i in range(n):
        if since_release >= 0:
            since_release += 1
        if switch_at is not None and i == switch_at:
            ctrl.set_mode(switch_mode)
        if release_at is not None and i == release_at:
            ctrl.start_stores_release()
            since_release = 0
        m = plant.model
        out['speed_ratio'][i] = plant.condition.speed_ratio
        out['released'][i] = stores is StoresConfiguration.RELEASED
        out['a'][i] = (m.a1, m.a2)
        out['b'][i] = (m.b0, m.b1)
        y = nan if i in nan_samples else plant.output
        out['y'][i] = y
        try:
            s = ctrl.step(y)
        except NonFiniteInputError:
            rejected += 1
            misses += 1
            u = u_hold
        else:
            out['u_commanded'][i], out['u_applied'][i] = s.u_commanded, s.u_applied
            out['saturated'][i], out['mode'][i] = s.saturated, s.mode.value
            out['theta'][i], out['beta'][i], out['p_trace'][i] = s.theta, s.beta, s.p_trace
            out['p_diagonal'][i], out['prediction_error'][i] = s.p_diagonal, s.prediction_error
            out['adapting'][i], out['answered'][i] = s.adapting, True
            out['samples_since_release'][i] = since_release
            u = u_hold = s.u_applied
        out['rejected'][i] = rejected
        out['deadline_misses'][i] = misses
        plant.advance(u)  # -> y_{i+1}
        if release_at is not None and i + 1 >= release_at:
            stores = StoresConfiguration.RELEASED  # y_{release_at} on comes from the new plant
        cond = FlightCondition(speed((i + 1) * dt), stores)
        if cond != plant.condition:
            plant.set_condition(cond)
    return SimulatedRun(
        config=cfg,
        noise=noise,
        dt=dt,
        initial_mode=initial_mode,
        switch_sample=switch_at,
        switch_mode=switch_mode if switch_at is not None else None,
        release_sample=release_at,
        dropped=frozenset(nan_samples),
        **out,
    )


def _zero(store: Typestore, desc: tuple[Any, Any]) -> Any:
    """Zero value of a field description (for fields added to a message after this code)."""
    kind, sub = desc
    if int(kind) == 1:  # BASE
        name = sub[0]
        return '' if name == 'string' else False if name == 'bool' else 0
    if int(kind) == 2:  # NAME
        return _Factory(store, sub)()
    if int(kind) == 3:  # ARRAY
        (skind, ssub), count = sub
        if int(skind) == 1 and ssub[0] not in ('string', 'bool'):
            return np.zeros(count, dtype=np.dtype(_NUMPY.get(ssub[0], 'f8')))
        return [_zero(store, (skind, ssub)) for _ in range(count)]
    return []  # SEQUENCE


_NUMPY = {
    'float32': 'f4',
    'float64': 'f8',
    'int8': 'i1',
    'uint8': 'u1',
    'byte': 'u1',
    'char': 'u1',
    'int16': 'i2',
    'uint16': 'u2',
    'int32': 'i4',
    'uint32': 'u4',
    'int64': 'i8',
    'uint64': 'u8',
}


class _Factory:
    """Build a message of ``typename``; fields not given are zero."""

    def __init__(self, store: Typestore, typename: str) -> None:
        self.store, self.cls = store, store.types[typename]
        self.fields = store.get_msgdef(typename).fields

    def __call__(self, **values: Any) -> Any:
        for name, desc in self.fields:
            if name not in values:
                values[name] = _zero(self.store, desc)
        return self.cls(**values)


class _Types:
    def __init__(self, store: Typestore) -> None:
        self.store = store

    def __getitem__(self, typename: str) -> _Factory:
        return _Factory(self.store, typename)


class _Bag:
    """Minimal helper around rosbags' Writer: one connection per topic, CDR messages."""

    def __init__(self, writer: Writer, store: Typestore) -> None:
        self.writer, self.store = writer, store
        self.connections: dict[str, Any] = {}
        self.types = _Types(store)

    def add(self, topic: str, msgtype: str) -> None:
        self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)

    def write(self, topic: str, stamp_ns: int, msg: Any) -> None:
        conn = self.connections[topic]
        self.writer.write(conn, stamp_ns, self.store.serialize_cdr(msg, conn.msgtype))


_TOPICS = {
    f'{NS}/modal_sensor': 'flutter_msgs/msg/ModalSensorSample',
    f'{NS}/aileron_command': 'flutter_msgs/msg/AileronCommand',
    f'{NS}/str_state': 'flutter_msgs/msg/StrState',
    f'{NS}/flight_condition': 'flutter_msgs/msg/FlightCondition',
    f'{NS}/plant_status': 'flutter_msgs/msg/PlantStatus',
    f'{NS}/stores_release': 'flutter_msgs/msg/StoresReleaseEvent',
    f'{NS}/supervisor_events': 'flutter_msgs/msg/SupervisorEvent',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
}


def write_run(
    folder: Path,
    sim: SimulatedRun,
    *,
    store: Typestore | None = None,
    topics: tuple[str, ...] | None = None,
    drop_sequences: frozenset[int] = frozenset(),
    scenario_name: str = 'synthetic',
) -> Path:
    """Write ``sim`` as a run folder ``folder`` (created) and return it.

    ``topics`` limits the bag to some topics (default: all); ``drop_sequences`` leaves sensor
    samples out of the bag (recording loss), while the other topics keep them.
    """
    folder = Path(folder)
    (folder / 'params').mkdir(parents=True, exist_ok=True)
    params = parameters_from_config(sim.config, sim.initial_mode)
    params['use_sim_time'] = True
    (folder / 'params' / 'str.yaml').write_text(
        yaml.safe_dump({'/**': {'ros__parameters': params}}, sort_keys=False), encoding='utf-8'
    )
    (folder / 'scenario.yaml').write_text(
        yaml.safe_dump({'name': scenario_name, 'duration': sim.n * sim.dt, 'namespace': NS}),
        encoding='utf-8',
    )
    store = build_typestore() if store is None else store
    wanted = tuple(_TOPICS) if topics is None else topics
    with Writer(folder / 'bag', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        bag = _Bag(writer, store)
        for topic in wanted:
            bag.add(topic, _TOPICS[topic])
        _write_messages(bag, sim, drop_sequences)
    return folder


def _write_messages(bag: _Bag, sim: SimulatedRun, drop: frozenset[int]) -> None:
    t = bag.types
    time_cls, header_cls = t['builtin_interfaces/msg/Time'], t['std_msgs/msg/Header']
    sensor_cls = t['flutter_msgs/msg/ModalSensorSample']
    cmd_cls, state_cls = t['flutter_msgs/msg/AileronCommand'], t['flutter_msgs/msg/StrState']
    cond_cls, status_cls = t['flutter_msgs/msg/FlightCondition'], t['flutter_msgs/msg/PlantStatus']
    release_cls = t['flutter_msgs/msg/StoresReleaseEvent']
    event_cls = t['flutter_msgs/msg/SupervisorEvent']
    diag_cls, status_d = (
        t['diagnostic_msgs/msg/DiagnosticArray'],
        t['diagnostic_msgs/msg/DiagnosticStatus'],
    )
    clock_cls = t['rosgraph_msgs/msg/Clock']
    have = bag.connections
    dt_ns = round(sim.dt * 1e9)
    last_speed = math.nan
    last_released = False
    for i in range(sim.n):
        ns = i * dt_ns
        stamp = time_cls(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

        def header(frame: str, stamp: Any = stamp) -> Any:
            return header_cls(stamp=stamp, frame_id=frame)

        if i > 0 and sim.switch_sample == i and f'{NS}/supervisor_events' in have:
            mode = sim.switch_mode.value if sim.switch_mode is not None else 0
            bag.write(
                f'{NS}/supervisor_events',
                ns - 1000,
                event_cls(
                    header=header('supervisor'),
                    sample_index=i,
                    action=1,
                    mode=mode,
                    detail='mode switch',
                ),
            )
        if sim.release_sample == i:
            for topic in (f'{NS}/stores_release', f'{NS}/supervisor_events'):
                if topic not in have:
                    continue
                msg = (
                    release_cls(
                        header=header('supervisor'), sample_index=i, source=0, reason='scheduled'
                    )
                    if topic.endswith('stores_release')
                    else event_cls(
                        header=header('supervisor'),
                        sample_index=max(i - 1, 0),
                        action=0,
                        mode=0,
                        detail='stores release',
                    )
                )
                bag.write(topic, ns - 900, msg)
        if '/clock' in have:
            bag.write('/clock', ns, clock_cls(clock=stamp))
        if f'{NS}/modal_sensor' in have and i not in drop:
            bag.write(
                f'{NS}/modal_sensor',
                ns + 100,
                sensor_cls(header=header('flutter_mode'), sequence=i, y=float(sim.y[i])),
            )
        released = bool(sim.released[i])
        speed = float(sim.speed_ratio[i])
        if f'{NS}/flight_condition' in have and (
            i % 100 == 0 or abs(speed - last_speed) >= 0.01 or released != last_released
        ):
            bag.write(
                f'{NS}/flight_condition',
                ns + 200,
                cond_cls(
                    header=header(''),
                    sample_index=i,
                    speed_ratio=speed,
                    stores=int(released),
                    plant_model='reduced',
                    a=np.array(sim.a[i]),
                    b=np.array(sim.b[i]),
                    c=np.zeros(2),
                    dt=sim.dt,
                    gust_intensity=sim.noise.gust,
                    sensor_noise_intensity=sim.noise.sensor,
                ),
            )
            last_speed, last_released = speed, released
        if sim.answered[i]:
            if f'{NS}/aileron_command' in have:
                bag.write(
                    f'{NS}/aileron_command',
                    ns + 300,
                    cmd_cls(
                        header=header('aileron'),
                        sample_stamp=stamp,
                        sample_sequence=i,
                        commanded=float(sim.u_commanded[i]),
                        applied=float(sim.u_applied[i]),
                        saturated=bool(sim.saturated[i]),
                        mode=int(sim.mode[i]),
                    ),
                )
            if f'{NS}/str_state' in have:
                bag.write(
                    f'{NS}/str_state',
                    ns + 400,
                    state_cls(
                        header=header('aileron'),
                        sample_index=i,
                        theta=np.array(sim.theta[i]),
                        beta=float(sim.beta[i]),
                        samples_since_release=int(sim.samples_since_release[i]),
                        p_trace=float(sim.p_trace[i]),
                        p_diagonal=np.array(sim.p_diagonal[i]),
                        prediction_error=float(sim.prediction_error[i]),
                        adaptation_enabled=bool(sim.adapting[i]),
                        mode=int(sim.mode[i]),
                        rejected_samples=int(sim.rejected[i]),
                    ),
                )
        missed = i > 0 and sim.deadline_misses[i] > sim.deadline_misses[i - 1]
        if f'{NS}/plant_status' in have and (i % 100 == 0 or missed):
            bag.write(
                f'{NS}/plant_status',
                ns + 500,
                status_cls(
                    header=header(''),
                    sample_index=i,
                    deadline_misses=int(sim.deadline_misses[i]),
                    late_commands=0,
                    holding_command=bool(missed),
                    loss_action='hold',
                    applied_command=float(np.nan_to_num(sim.u_applied[i])),
                ),
            )
        if '/diagnostics' in have and i % 100 == 0:
            bag.write(
                '/diagnostics',
                ns + 600,
                diag_cls(
                    header=header(''),
                    status=[
                        status_d(
                            level=b'\x00'[0],
                            name='flutter/supervisor',
                            message='ok',
                            hardware_id='',
                            values=[],
                        )
                    ],
                ),
            )
