"""Synthetic run folders: the core's closed loop, written as the node graph publishes it.

:func:`simulate` runs the core's one closed loop,
:func:`flutter_core.simulation.simulate_closed_loop`, with
:class:`~flutter_core.plant.ReducedOrderPlant` and
:class:`~flutter_core.selftuner.SelfTuningRegulator`, and adds what the nodes add around
them in a lockstep run:

* the STR node: it answers every sample it receives, a non-finite ``y`` too (the core gates it
  and answers from its prediction: ``StrState.gated_samples``); a sample that never reaches it
  (``unanswered_samples``: lost on the way) gets no command and no state, and the next one is
  a gap of the node's sequence rule; the plant's status of a held command is put into the
  regressor just after the step on the sample it comes with
  (:class:`~flutter_analysis.str_sequence.NodeSequence`, the node's book-keeping); a mode switch or
  stores release applies before its sample; ``samples_since_release`` counts the STR's steps
  from the release;
* the plant node: the command answering ``y_t`` acts on ``y_{t+1}``; a missing one is held
  (:class:`flutter_plant_node.loop_timing.CommandLatch`, the plant node's own book-keeping),
  a deadline miss; the released plant produces the sample the release event names, and the
  speed schedule changes the coefficients after each sample, as the plant node does;
* the supervisor: its divergence and controller-loss watch per sample
  (:class:`flutter_supervisor.watch.LoopWatch` with the supervisor node's defaults).

:func:`write_run` writes the result as a run folder (``bag/`` as rosbag2 v9 MCAP with the
project's schemas, ``scenario.yaml``, ``params/str.yaml``) with the messages, fields and
publication rules of the nodes; docs/analysis.md ("Synthetic runs") lists where it still
differs from a recorded run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, cast

import numpy as np
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer

from flutter_core.flight import FlightCondition, StoresConfiguration, reduced_model_at
from flutter_core.models import DEFAULT_NOISE, NoiseIntensities
from flutter_core.plant import ReducedOrderPlant
from flutter_core.selftuner import (
    ControllerMode,
    SelfTuningRegulator,
    StrConfig,
    StrStep,
    str_state_fields,
)
from flutter_core.simulation import ScheduledEvent, simulate_closed_loop
from flutter_plant_node.loop_timing import CommandLatch, LossAction
from flutter_recorder.typestore import build_typestore
from flutter_supervisor.watch import Health, LoopWatch

from .str_sequence import NodeSequence
from .strparams import parameters_from_config

if TYPE_CHECKING:
    from numpy.typing import NDArray
    from rosbags.typesys.store import Typestore

__all__ = [
    'SimulatedRun',
    'SupervisorTrace',
    'simulate',
    'write_messages',
    'write_run',
]

NS = '/flutter'

#: The plant node's publication rules: a ``FlightCondition`` and a ``PlantStatus`` every
#: ``sample_rate`` samples (1 s), and a ``FlightCondition`` whenever V/Vf moved by
#: ``CONDITION_SPEED_STEP`` since the last one (``plant_node._publish_condition``).
STATUS_PERIOD = 100
CONDITION_SPEED_STEP = 1e-3
#: The plant node's ``loss_action`` and ``loss_after_samples`` defaults.
LOSS_ACTION = LossAction.HOLD
LOSS_AFTER = 10
#: The supervisor node's defaults: ``event_lead_samples`` (an event is sent this many samples
#: ahead of the sample it names) and its watch (``watch_window_samples``,
#: ``divergence_rms_y`` [g], ``divergence_saturation``, ``controller_loss_samples``).
EVENT_LEAD_SAMPLES = 50
WATCH_WINDOW = 100
WATCH_RMS_Y_LIMIT = 0.5
WATCH_SATURATION_LIMIT = 0.5
WATCH_LOSS_AFTER = 10


class SupervisorTrace(NamedTuple):
    """The supervisor's view after each sample (its ``SupervisorStatus``), by sample."""

    health: NDArray[np.int64]  # flutter_supervisor.watch.Health
    rms_y: NDArray[np.float64]  # rms y over the watch window [g]
    saturation_fraction: NDArray[np.float64]  # saturated share of the window's commands
    controller_lost: NDArray[np.bool_]
    stores_released: NDArray[np.bool_]  # the release has been commanded
    mode_switch_sample: NDArray[np.int64]  # the announced switch sample; -1 none


@dataclass
class SimulatedRun:
    """Everything the graph would have published, indexed by sample (NaN/-1 where none).

    ``y`` is the published measurement (NaN where a sample was dropped). The STR's
    quantities (``u_*``, ``theta``, ``beta``, ...) are NaN/-1/False where it answered
    nothing; ``steps`` holds the core's :class:`~flutter_core.selftuner.StrStep` of each
    answered sample. The flight condition (``speed_ratio``, ``released``, ``a``, ``b``, ``c``)
    is the one the plant node states for each sample. ``deadline_misses`` and
    ``holding_command`` are the plant's status as it publishes ``y_t`` (misses of the samples
    before ``t``); ``final_deadline_misses`` includes the last sample's.
    """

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
    c: NDArray[np.float64]
    deadline_misses: NDArray[np.int64]
    holding_command: NDArray[np.bool_]
    applied_command: NDArray[np.float64]  # what the plant applied to produce y_t [rad]
    final_deadline_misses: int
    final_holding_command: bool
    final_applied_command: float
    supervisor: SupervisorTrace
    steps: tuple[StrStep | None, ...]
    diverged: bool = False
    switch_sample: int | None = None
    switch_mode: ControllerMode | None = None
    release_sample: int | None = None
    dropped: frozenset[int] = field(default_factory=frozenset)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.y.size)


class _Held(NamedTuple):
    """What :func:`simulate_closed_loop` reads of a step, for a sample the STR never got."""

    u_commanded: float
    u_applied: float
    saturated: bool
    theta: tuple[float, float, float, float]
    beta: float
    prediction_error: float
    p_trace: float
    mode: ControllerMode
    adapting: bool


class _LatchState(NamedTuple):
    deadline_misses: int
    holding: bool
    applied: float


class _GraphRegulator(SelfTuningRegulator):
    """The regulator as the core loop sees it through the graph: STR node and plant latch.

    :func:`simulate_closed_loop` hands it the plant's ``y_t``; it answers with what the
    plant then applies: the STR's command, or, for a sample that never reached the STR, the
    command the plant's :class:`CommandLatch` holds. It keeps what the STR node publishes.
    """

    def __init__(
        self,
        config: StrConfig,
        *,
        mode: ControllerMode,
        plant: ReducedOrderPlant,
        dropped: frozenset[int],
        nan: frozenset[int],
    ) -> None:
        super().__init__(config, mode=mode)
        self._plant = plant
        self._dropped = dropped
        self._nan = nan
        self.latch = CommandLatch(loss_action=LOSS_ACTION, loss_after=LOSS_AFTER)
        self.published: list[float] = []
        self.answers: list[StrStep | None] = []
        self.since_release: list[int] = []
        self.rejected: list[int] = []
        self.latch_states: list[_LatchState] = []
        self._since_release = -1
        self._release_pending = False
        self.node = NodeSequence(self)  # the STR node's sequence rule and hold corrections

    def latch_state(self) -> _LatchState:
        """The plant's status fields now."""
        latch = self.latch
        return _LatchState(latch.deadline_misses, latch.consecutive_misses > 0, latch.applied)

    def start_stores_release(self) -> None:
        """Start the beta schedule; the STR node's ``samples_since_release`` restarts at 0."""
        super().start_stores_release()
        self._release_pending = True

    def step(self, y: float) -> StrStep:
        """Publish ``y_t`` (NaN if asked), let the STR answer, return what the plant applies."""
        index = self._plant.index
        self.latch_states.append(self.latch_state())
        published = math.nan if index in self._nan else float(y)
        self.published.append(published)
        answer: StrStep | None
        if index in self._dropped:  # never reached the STR: no command, no state
            answer = None
        else:
            self.node.admit(index)  # the next one after a lost sample is a gap
            answer = super().step(published)  # a NaN is gated and answered
            self.node.stepped(index)
            # The STR node counts its own steps from the release (_apply_due_events).
            if self._since_release >= 0:
                self._since_release += 1
            if self._release_pending:
                self._since_release, self._release_pending = 0, False
            self.latch.offer(index, answer.u_applied, newest_published=index)
        self.answers.append(answer)
        self.since_release.append(self._since_release)
        self.rejected.append(0)  # no duplicates or replays in a synthetic run
        self._plant_status(index)
        applied = self.latch.take(index)
        if answer is not None:
            return answer
        held = _Held(
            u_commanded=applied,
            u_applied=applied,
            saturated=False,
            theta=self.theta,
            beta=self.beta,
            prediction_error=math.nan,
            p_trace=math.nan,
            mode=self.mode,
            adapting=False,
        )
        return cast('StrStep', held)  # the loop reads only these fields

    def _plant_status(self, index: int) -> None:
        """The ``PlantStatus`` the plant publishes with ``y_index``, as the node takes it.

        It comes after the sample (``_Publisher``), and the STR steps on the sample first.
        """
        states = self.latch_states
        if index == 0:
            return
        missed = states[index].deadline_misses > states[index - 1].deadline_misses
        if missed or index % STATUS_PERIOD == 0:
            status = states[index]
            self.node.plant_status(index, holding=status.holding, applied=status.applied)


def _stores(index: int, release_at: int | None) -> StoresConfiguration:
    released = release_at is not None and index >= release_at
    return StoresConfiguration.RELEASED if released else StoresConfiguration.CARRIED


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
    unanswered_samples: frozenset[int] = frozenset(),
    dt: float = 0.01,
) -> SimulatedRun:
    """Run the closed loop for ``steps`` samples, as the graph runs it in lockstep.

    Parameters
    ----------
    steps : int
        Number of samples.
    speed_ratio : float or callable
        ``V/Vf`` (constant, or a function of time in seconds). As in the plant node, the
        coefficients that produce ``y_{t+1}`` are those at ``V/Vf(t * dt)``.
    seed : int
        Noise seed of the plant.
    config : StrConfig, optional
        The STR's configuration (default ``StrConfig()``).
    initial_mode : ControllerMode
        The STR's mode at the start.
    switch_at, switch_mode : int, ControllerMode
        The STR switches to ``switch_mode`` just before sample ``switch_at``.
    release_at : int, optional
        The ``StoresReleaseEvent.sample_index`` (>= 1): ``y_t`` for ``t >= release_at``
        comes from the released plant, the STR starts its beta schedule before that sample
        (its ``samples_since_release`` is 0 there) and the flight condition says released from
        that sample on.
    noise : NoiseIntensities
        Gust and sensor-noise intensities.
    nan_samples : set of int
        Samples published as NaN: the STR gates them and answers from its prediction.
    unanswered_samples : set of int
        Samples that never reach the STR (no command, no state): the plant counts a deadline
        miss and holds the last command.
    dt : float
        Sample time [s].

    Raises
    ------
    ValueError
        ``release_at`` < 1 (the plant can only release before producing a sample).
    """
    if release_at is not None and release_at < 1:
        raise ValueError(f'release_at must be >= 1, not {release_at}')
    cfg = StrConfig() if config is None else config
    speed = speed_ratio if callable(speed_ratio) else (lambda _t, r=float(speed_ratio): r)

    def schedule(t: float) -> FlightCondition:
        # Before sample k: the coefficients for y_{k+1}. The plant node switches to the
        # released plant before producing the sample the release event names.
        k = round(t / dt)
        return FlightCondition(speed(k * dt), _stores(k + 1, release_at))

    plant = ReducedOrderPlant(condition=schedule(0.0), noise=noise, seed=seed, dt=dt)
    regulator = _GraphRegulator(
        cfg,
        mode=initial_mode,
        plant=plant,
        dropped=frozenset(unanswered_samples),
        nan=frozenset(nan_samples),
    )
    events: list[ScheduledEvent] = []
    if switch_at is not None:
        events.append(ScheduledEvent(switch_at, lambda c, _p: c.set_mode(switch_mode)))
    if release_at is not None:
        events.append(ScheduledEvent(release_at, lambda c, _p: c.start_stores_release()))
    result = simulate_closed_loop(
        plant=plant,
        controller=regulator,
        steps=int(steps),
        condition_schedule=schedule,
        events=events,
        divergence_limit=math.inf,  # only a non-finite y stops it; the run ends there
    )
    return _collect(
        regulator,
        config=cfg,
        noise=noise,
        dt=dt,
        speed=speed,
        initial_mode=initial_mode,
        switch_at=switch_at,
        switch_mode=switch_mode,
        release_at=release_at,
        dropped=frozenset(unanswered_samples),
        diverged=result.diverged,
    )


def _collect(
    regulator: _GraphRegulator,
    *,
    config: StrConfig,
    noise: NoiseIntensities,
    dt: float,
    speed: Callable[[float], float],
    initial_mode: ControllerMode,
    switch_at: int | None,
    switch_mode: ControllerMode,
    release_at: int | None,
    dropped: frozenset[int],
    diverged: bool,
) -> SimulatedRun:
    """Arrays of what the nodes publish, from the regulator's record of the run."""
    answers = tuple(regulator.answers)
    n = len(answers)
    nan = math.nan
    hold = _Held(nan, nan, False, (nan,) * 4, nan, nan, nan, ControllerMode.OPEN_LOOP, False)

    def column(name: str, dtype: type) -> NDArray[Any]:
        """One StrStep attribute by sample; NaN/False where the STR answered nothing."""
        return np.array([getattr(s if s is not None else hold, name) for s in answers], dtype)

    answered = np.array([s is not None for s in answers], dtype=bool)
    mode = np.array([s.mode.value if s is not None else -1 for s in answers], dtype=np.int64)
    conditions = [FlightCondition(speed(k * dt), _stores(k, release_at)) for k in range(n)]
    models = {cond: reduced_model_at(cond, dt=dt) for cond in set(conditions)}
    states = regulator.latch_states
    final = regulator.latch_state()
    y = np.array(regulator.published, dtype=float)
    saturated = column('saturated', bool)
    return SimulatedRun(
        config=config,
        noise=noise,
        dt=dt,
        initial_mode=initial_mode,
        y=y,
        u_commanded=column('u_commanded', float),
        u_applied=column('u_applied', float),
        saturated=saturated,
        mode=mode,
        theta=column('theta', float).reshape(n, 4),
        beta=column('beta', float),
        p_trace=column('p_trace', float),
        p_diagonal=np.array(
            [s.p_diagonal if s is not None else (nan,) * 4 for s in answers], float
        ).reshape(n, 4),
        prediction_error=column('prediction_error', float),
        adapting=column('adapting', bool),
        samples_since_release=np.where(
            answered, np.array(regulator.since_release, dtype=np.int64), -1
        ),
        rejected=np.array(regulator.rejected, dtype=np.int64),
        answered=answered,
        speed_ratio=np.array([c.speed_ratio for c in conditions], dtype=float),
        released=np.array(
            [c.stores is StoresConfiguration.RELEASED for c in conditions], dtype=bool
        ),
        a=np.array([(models[c].a1, models[c].a2) for c in conditions], dtype=float),
        b=np.array([(models[c].b0, models[c].b1) for c in conditions], dtype=float),
        c=np.array([(models[c].c1, models[c].c2) for c in conditions], dtype=float),
        deadline_misses=np.array([s.deadline_misses for s in states], dtype=np.int64),
        holding_command=np.array([s.holding for s in states], dtype=bool),
        applied_command=np.array([s.applied for s in states], dtype=float),
        final_deadline_misses=final.deadline_misses,
        final_holding_command=final.holding,
        final_applied_command=final.applied,
        supervisor=_supervise(y, answered, saturated, switch_at, release_at),
        steps=answers,
        diverged=diverged,
        switch_sample=switch_at,
        switch_mode=switch_mode if switch_at is not None else None,
        release_sample=release_at,
        dropped=dropped,
    )


def _announced(sample: int | None) -> int | None:
    """When the supervisor sends an event for ``sample``: ``event_lead_samples`` ahead."""
    return None if sample is None else max(0, sample - EVENT_LEAD_SAMPLES)


def _supervise(
    y: NDArray[np.float64],
    answered: NDArray[np.bool_],
    saturated: NDArray[np.bool_],
    switch_at: int | None,
    release_at: int | None,
) -> SupervisorTrace:
    """The supervisor's status per sample: y_t in its window, then the command answering it."""
    watch = LoopWatch(
        window=WATCH_WINDOW,
        rms_y_limit=WATCH_RMS_Y_LIMIT,
        saturation_limit=WATCH_SATURATION_LIMIT,
        loss_after=WATCH_LOSS_AFTER,
    )
    n = y.size
    health = np.zeros(n, dtype=np.int64)
    rms_y, fraction = np.zeros(n), np.zeros(n)
    lost = np.zeros(n, dtype=bool)
    for k in range(n):
        watch.on_sample(float(y[k]))
        health[k] = int(watch.health)
        rms_y[k], fraction[k], lost[k] = (
            watch.rms_y,
            watch.saturation_fraction,
            watch.controller_lost,
        )
        if answered[k]:
            watch.on_command(bool(saturated[k]))
    samples = np.arange(n)
    release_sent, switch_sent = _announced(release_at), _announced(switch_at)
    stores_released = samples >= release_sent if release_sent is not None else np.zeros(n, bool)
    switch = np.full(n, -1, dtype=np.int64)
    if switch_at is not None and switch_sent is not None:
        switch[samples >= switch_sent] = switch_at
    return SupervisorTrace(health, rms_y, fraction, lost, stores_released.astype(bool), switch)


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
        if topic not in self.connections:
            return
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
    f'{NS}/supervisor_status': 'flutter_msgs/msg/SupervisorStatus',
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

    Every message of sample ``t`` is logged at ``t * dt`` and stamped with it, as the
    recorder logs a lockstep run (at the messages' stamps). ``topics`` limits the bag to
    some topics (default: all); ``drop_sequences`` leaves sensor samples out of the bag
    (recording loss), while the other topics keep them.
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
        _Publisher(bag, sim, drop_sequences).publish()
    return folder


def write_messages(
    bag_dir: Path,
    messages: Iterable[tuple[str, dict[str, Any]]],
    *,
    store: Typestore | None = None,
    dt_ns: int = 1_000_000,
) -> Path:
    """Write ``messages`` as a bag ``bag_dir`` (created), in this order, and return it.

    Each message is ``(topic, fields)``: a topic of the graph under ``/flutter`` without the
    namespace (``'modal_sensor'``, ``'plant_status'``, ...) and its fields (the others are
    zero; a ``header`` is stamped with the log time). The ``k``-th message is logged at
    ``k * dt_ns``, so the bag keeps this order: a hand-made message sequence for a test
    (duplicates, a restart) that :func:`simulate` cannot make.
    """
    store = build_typestore() if store is None else store
    with Writer(bag_dir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        bag = _Bag(writer, store)
        for k, (topic, given) in enumerate(messages):
            name = f'{NS}/{topic}'
            fields = dict(given)
            if name not in bag.connections:
                bag.add(name, _TOPICS[name])
            ns = k * dt_ns
            factory = bag.types[_TOPICS[name]]
            if any(f == 'header' for f, _ in factory.fields):
                stamp = bag.types['builtin_interfaces/msg/Time'](
                    sec=ns // 10**9, nanosec=ns % 10**9
                )
                fields = {'header': bag.types['std_msgs/msg/Header'](stamp=stamp), **fields}
            bag.write(name, ns, factory(**fields))
    return Path(bag_dir)


class _Publisher:
    """Writes the messages of each sample in the order the nodes send them."""

    def __init__(self, bag: _Bag, sim: SimulatedRun, drop: frozenset[int]) -> None:
        self.bag, self.sim, self.drop = bag, sim, drop
        t = bag.types
        self.time = t['builtin_interfaces/msg/Time']
        self.header_cls = t['std_msgs/msg/Header']
        self.sensor = t['flutter_msgs/msg/ModalSensorSample']
        self.command = t['flutter_msgs/msg/AileronCommand']
        self.state = t['flutter_msgs/msg/StrState']
        self.condition = t['flutter_msgs/msg/FlightCondition']
        self.status = t['flutter_msgs/msg/PlantStatus']
        self.release = t['flutter_msgs/msg/StoresReleaseEvent']
        self.event = t['flutter_msgs/msg/SupervisorEvent']
        self.supervisor_status = t['flutter_msgs/msg/SupervisorStatus']
        self.diagnostics = t['diagnostic_msgs/msg/DiagnosticArray']
        self.diagnostic = t['diagnostic_msgs/msg/DiagnosticStatus']
        self.key_value = t['diagnostic_msgs/msg/KeyValue']
        self.clock = t['rosgraph_msgs/msg/Clock']
        self.dt_ns = round(sim.dt * 1e9)
        self.ns = 0
        self.stamp: Any = None
        self.last_speed = math.nan
        self.last_released = False
        self.last_health = Health.OK
        self.last_lost = False

    def header(self, frame: str = '') -> Any:
        return self.header_cls(stamp=self.stamp, frame_id=frame)

    def write(self, topic: str, msg: Any) -> None:
        self.bag.write(topic, self.ns, msg)

    def publish(self) -> None:
        sim = self.sim
        for k in range(sim.n):
            self.ns = k * self.dt_ns
            self.stamp = self.time(sec=self.ns // 10**9, nanosec=self.ns % 10**9)
            if k == 0:
                self._condition(0)  # before sample 0 (plant node start-up)
            self._plant_sample(k)
            self._supervisor_sample(k)
            if sim.answered[k]:
                self._str_answer(k)
        if sim.n:  # the plant's last status, when it stops
            self._plant_status(sim.n - 1, final=True)

    # -- plant -------------------------------------------------------------------------
    def _plant_sample(self, k: int) -> None:
        sim = self.sim
        if k not in self.drop:
            self.write(
                f'{NS}/modal_sensor',
                self.sensor(header=self.header('flutter_mode'), sequence=k, y=float(sim.y[k])),
            )
        self.write('/clock', self.clock(clock=self.stamp))
        if k == 0:
            return
        speed, released = float(sim.speed_ratio[k]), bool(sim.released[k])
        if (
            released != self.last_released
            or abs(speed - self.last_speed) >= CONDITION_SPEED_STEP
            or k % STATUS_PERIOD == 0
        ):
            self._condition(k)
        missed = sim.deadline_misses[k] > sim.deadline_misses[k - 1]
        if missed or k % STATUS_PERIOD == 0:
            self._plant_status(k)

    def _condition(self, k: int) -> None:
        sim = self.sim
        self.write(
            f'{NS}/flight_condition',
            self.condition(
                header=self.header(),
                sample_index=k,
                speed_ratio=float(sim.speed_ratio[k]),
                stores=int(sim.released[k]),
                plant_model='reduced',
                a=np.array(sim.a[k]),
                b=np.array(sim.b[k]),
                c=np.array(sim.c[k]),
                dt=sim.dt,
                gust_intensity=float(sim.noise.gust),
                sensor_noise_intensity=float(sim.noise.sensor),
            ),
        )
        self.last_speed, self.last_released = float(sim.speed_ratio[k]), bool(sim.released[k])

    def _plant_status(self, k: int, *, final: bool = False) -> None:
        sim = self.sim
        if final:
            misses, holding = sim.final_deadline_misses, sim.final_holding_command
            applied = sim.final_applied_command
        else:
            misses, holding = int(sim.deadline_misses[k]), bool(sim.holding_command[k])
            applied = float(sim.applied_command[k])
        self.write(
            f'{NS}/plant_status',
            self.status(
                header=self.header(),
                sample_index=k,
                deadline_misses=misses,
                late_commands=0,
                holding_command=holding,
                loss_action=LOSS_ACTION.value,
                applied_command=applied,
                structural_limit=0.0,
                diverged=False,
                divergence_sample=-1,
                divergence_time=math.nan,
            ),
        )

    # -- supervisor --------------------------------------------------------------------
    def _supervisor_sample(self, k: int) -> None:
        sim, trace = self.sim, self.sim.supervisor
        if _announced(sim.release_sample) == k:
            assert sim.release_sample is not None
            reason = f'scheduled at t = {sim.release_sample * sim.dt:g} s'
            self.write(
                f'{NS}/stores_release',
                self.release(
                    header=self.header(),
                    sample_index=sim.release_sample,
                    source=0,  # SOURCE_SCHEDULE
                    reason=reason,
                ),
            )
            self._event(
                k, 'STORES_RELEASE', f'stores release from sample {sim.release_sample}: {reason}'
            )
        if _announced(sim.switch_sample) == k and sim.switch_mode is not None:
            self._event(
                k,
                'MODE_SWITCH',
                f'{sim.switch_mode.name} from sample {sim.switch_sample} '
                f'(V/Vf = {sim.speed_ratio[k]:.3f})',
                mode=sim.switch_mode.value,
            )
        health, lost = Health(int(trace.health[k])), bool(trace.controller_lost[k])
        if lost != self.last_lost:
            self._event(k, 'CONTROLLER_LOST' if lost else 'CONTROLLER_BACK', self._text(k))
            self.last_lost = lost
        changed = health != self.last_health
        if changed:
            if health != Health.OK and self.last_health == Health.OK:
                self._event(k, 'DIVERGENCE', self._text(k))
            elif health == Health.OK:
                self._event(k, 'RECOVERED', self._text(k))
            self.last_health = health
        if changed or (k > 0 and k % STATUS_PERIOD == 0):
            self._diagnostics(k)
        self.write(
            f'{NS}/supervisor_status',
            self.supervisor_status(
                header=self.header(),
                sample_index=k,
                health=int(health),
                rms_y=float(trace.rms_y[k]),
                saturation_fraction=float(trace.saturation_fraction[k]),
                controller_lost=lost,
                stores_released=bool(trace.stores_released[k]),
                mode_switch_sample=int(trace.mode_switch_sample[k]),
            ),
        )

    def _event(self, k: int, action: str, detail: str, *, mode: int = 0) -> None:
        self.write(
            f'{NS}/supervisor_events',
            self.event(
                header=self.header(),
                sample_index=k,
                action=int(getattr(self.event.cls, f'ACTION_{action}')),
                mode=mode,
                detail=detail,
            ),
        )

    def _text(self, k: int) -> str:
        trace = self.sim.supervisor
        lost = 'controller lost' if trace.controller_lost[k] else 'controller alive'
        return (
            f'rms y {trace.rms_y[k]:.3f} g, saturated '
            f'{100 * trace.saturation_fraction[k]:.0f} %, {lost}'
        )

    def _diagnostics(self, k: int) -> None:
        sim, trace = self.sim, self.sim.supervisor
        values = {
            'rms_y_g': f'{trace.rms_y[k]:.6g}',
            'saturation_fraction': f'{trace.saturation_fraction[k]:.4f}',
            'controller_lost': str(bool(trace.controller_lost[k])),
            'speed_ratio': f'{sim.speed_ratio[k]:.4f}',
            'stores_released': str(bool(trace.stores_released[k])),
            'sample_index': str(k),
        }
        self.write(
            '/diagnostics',
            self.diagnostics(
                header=self.header(),
                status=[
                    self.diagnostic(
                        level=int(trace.health[k]),
                        name='flutter_str: loop',
                        message=self._text(k),
                        hardware_id='flutter',
                        values=[self.key_value(key=key, value=v) for key, v in values.items()],
                    )
                ],
            ),
        )

    # -- STR ---------------------------------------------------------------------------
    def _str_answer(self, k: int) -> None:
        sim = self.sim
        step = sim.steps[k]
        header = self.header('aileron')
        self.write(
            f'{NS}/aileron_command',
            self.command(
                header=header,
                sample_stamp=self.stamp,
                sample_sequence=k,
                commanded=float(sim.u_commanded[k]),
                applied=float(sim.u_applied[k]),
                saturated=bool(sim.saturated[k]),
                mode=int(sim.mode[k]),
                fallback=bool(step.fallback),
            ),
        )
        fields = str_state_fields(step)  # the STR node's own mapping
        fields['theta'] = np.array(fields['theta'])
        fields['p_diagonal'] = np.array(fields['p_diagonal'])
        self.write(
            f'{NS}/str_state',
            self.state(
                header=header,
                sample_index=k,
                samples_since_release=int(sim.samples_since_release[k]),
                rejected_samples=int(sim.rejected[k]),
                late_events=0,
                **fields,
            ),
        )
