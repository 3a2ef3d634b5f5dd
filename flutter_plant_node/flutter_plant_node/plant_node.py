"""Plant node: the flutter model, sampled at ``sample_rate`` (100 Hz), closed through DDS.

Publishes the combined modal sensor sample ``y_t``; applies the aileron command answering
``y_{t-1}`` (k = 1) before producing ``y_t``. Two clocking modes:

* real time: a steady-clock timer at the sample rate. A command that has not arrived by the
  next tick is a deadline miss: the previous command is held (or zeroed once the controller is
  declared lost, per ``loss_action``).
* lockstep: the plant advances one sample as soon as the command answering the previous one
  arrives, and publishes ``/clock``; the other nodes run with ``use_sim_time``. A missing
  answer is waited for ``lockstep_timeout`` seconds of wall time, then treated as a miss.

Both models are discretised at ``1 / sample_rate`` (model and noise), so the rate changes the
clock, not the physics. When ``|y|`` crosses ``structural_limit`` the run is declared diverged:
the plant publishes PlantStatus at once, stops producing samples and exits with
``EXIT_DIVERGED``.

Every topic is written through ``GuardedPublisher``: a failed write (a RELIABLE writer
blocked by a reader fallen behind, then failed by rcl) is counted and logged, throttled, and
the loop goes on with the next sample; the counts are in the log line at the end. The
per-sample timing of ``latency_log`` (``timing_log.py``) is kept only when a log is asked for.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from flutter_core import (
    FlightCondition,
    FlutterCoreError,
    NoiseIntensities,
    ReducedOrderPlant,
    StoresConfiguration,
    ramp_speed_ratio,
)
from flutter_core.full_order import FullOrderPlant
from flutter_msgs.msg import (
    AileronCommand,
    ModalSensorSample,
    PlantStatus,
    StoresReleaseEvent,
    StructuralState,
    SupervisorStatus,
)
from flutter_msgs.msg import FlightCondition as FlightConditionMsg
from flutter_node_common.authentication import KeystoreError
from flutter_node_common.conversions import seconds_to_time
from flutter_node_common.graph import (
    AILERON_COMMAND,
    CLOCK_TOPIC,
    FLIGHT_CONDITION,
    MODAL_SENSOR,
    PLANT_STATUS,
    STORES_RELEASE,
    STRUCTURAL_STATE,
    SUPERVISOR_STATUS,
    TopicSpec,
    qos_for,
)
from flutter_node_common.message_auth import (
    ControlAuth,
    declare_counter_floor,
    declare_keystore,
)
from flutter_node_common.parameters import LoggedParameterChanges, declare, float_range, int_range
from flutter_node_common.publishing import GuardedPublisher, wait_for_acknowledgements
from flutter_node_common.readers import (
    declare_expected_reader_nodes,
    declare_expected_readers,
    describe_shortfall,
    graph_readers,
    shortfall,
)
from flutter_node_common.runtime import EXIT_DIVERGED, run_node
from flutter_plant_node.loop_timing import CommandLatch, LossAction
from flutter_plant_node.structural_limit import (
    DEFAULT_STRUCTURAL_LIMIT,
    Divergence,
    StructuralLimit,
)
from flutter_plant_node.timing_log import TimingLog

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time as TimeMsg

__all__ = ['PlantNode', 'main']


#: Refused messages logged one by one; the rest are counted in plant_status.
_LOGGED_REFUSALS = 20

_STORES_TO_MSG = {
    StoresConfiguration.CARRIED: FlightConditionMsg.STORES_CARRIED,
    StoresConfiguration.RELEASED: FlightConditionMsg.STORES_RELEASED,
}


class PlantNode(LoggedParameterChanges, Node):
    """Runs the reduced-order flutter plant and exchanges y and u over DDS."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('plant', **kwargs)  # type: ignore[arg-type]
        self.exit_code = 0
        self._declare_parameters()
        p = self._params
        self._dt = 1.0 / p['sample_rate']
        self._condition = FlightCondition(
            speed_ratio=self._speed_at(0.0), stores=StoresConfiguration.CARRIED
        )
        noise = NoiseIntensities(gust=p['gust_intensity'], sensor=p['sensor_noise_intensity'])
        try:
            # The model and its noise are discretised at the sample interval of the clock.
            if p['plant_model'] == 'reduced':
                self._plant = ReducedOrderPlant(
                    condition=self._condition,
                    noise=noise,
                    seed=p['seed'],
                    variation=p['variation'],
                    dt=self._dt,
                )
                self._model_name = 'reduced'
            else:
                self._plant = FullOrderPlant(
                    condition=self._condition,
                    configuration=p['configuration'],
                    noise=noise,
                    seed=p['seed'],
                    variation=p['variation'],
                    dt=self._dt,
                )
                self._model_name = f'full_order/configuration_{p["configuration"]}'
        except FlutterCoreError as error:  # e.g. a sample rate too low for the flutter mode
            self.get_logger().fatal(f'plant cannot start: {error}')
            raise
        self._limit = StructuralLimit(p['structural_limit'])
        self._truth = self._plant.model  # second-order truth; costly to refit for full order
        self._truth_index = -1
        self._latch = CommandLatch(
            loss_action=LossAction(p['loss_action']),
            loss_after=p['loss_after_samples'],
            limit=p['actuator_limit'],
        )
        try:  # the keystore of a secured run: a bad one stops the plant before sample 0
            self._auth = ControlAuth(
                'plant',
                declare_keystore(self),
                (AILERON_COMMAND.name, STORES_RELEASE.name, SUPERVISOR_STATUS.name),
                counter_floor=declare_counter_floor(self),
            )
        except KeystoreError as error:
            self.get_logger().fatal(f'plant cannot start: {error}')
            raise
        self._refused_commands = 0  # not authenticated (the latch counts its own refusals)
        self._refused_messages = 0
        self._index = -1  # sequence of the last published sample
        self._release_sample: int | None = None  # first sample of the released plant
        # Lockstep's second gate: the supervisor has handled the last sample.
        self._gate_on_supervisor = bool(self._params['lockstep_supervisor_gate'])
        self._supervisor_done = -1
        self._supervisor_misses = 0
        self._late_events = 0
        self._started = False
        self._finished = False
        self._waiting_since = 0.0
        self._published_condition_speed = float('nan')
        self._condition_changed = True
        # Benchmark instrumentation: nothing per sample is kept unless a log is asked for.
        self._timing = (
            TimingLog.for_run(duration_s=p['duration'], sample_rate=p['sample_rate'])
            if p['latency_log']
            else None
        )

        # Every writer guarded: one failed write must not end the plant (publishing.py).
        def guarded(kind: type, spec: TopicSpec) -> GuardedPublisher:
            return GuardedPublisher(
                self.create_publisher(kind, spec.name, qos_for(spec)), self.get_logger()
            )

        self._sensor_pub = guarded(ModalSensorSample, MODAL_SENSOR)
        self._condition_pub = guarded(FlightConditionMsg, FLIGHT_CONDITION)
        self._status_pub = guarded(PlantStatus, PLANT_STATUS)
        # Full order only: the reduced (modal) model has no pitch, and its loop is benchmarked.
        self._structure_pub = (
            guarded(StructuralState, STRUCTURAL_STATE)
            if isinstance(self._plant, FullOrderPlant)
            else None
        )
        self._clock_pub = guarded(ClockMsg, CLOCK_TOPIC) if p['lockstep'] else None
        self.create_subscription(
            AileronCommand, AILERON_COMMAND.name, self._on_command, qos_for(AILERON_COMMAND)
        )
        if p['lockstep'] and p['lockstep_supervisor_gate']:  # no wake-ups for nothing in real time
            self.create_subscription(
                SupervisorStatus,
                SUPERVISOR_STATUS.name,
                self._on_supervisor_status,
                qos_for(SUPERVISOR_STATUS),
            )
        self.create_subscription(
            StoresReleaseEvent,
            STORES_RELEASE.name,
            self._on_stores_release,
            qos_for(STORES_RELEASE),
        )

        # The per-sample writers that the start waits for (besides the sensor's count).
        self._writers = {
            PLANT_STATUS.name: self._status_pub,
            **({STRUCTURAL_STATE.name: self._structure_pub} if self._structure_pub else {}),
        }
        self._expected_readers = declare_expected_readers(self)
        shortfall(self._writers, self._expected_readers)  # a topic it does not write: error
        # Who must be reading, by node name: a rogue reader must not stand in for the STR.
        self._reader_nodes = declare_expected_reader_nodes(self)
        self._gated = {MODAL_SENSOR.name: self._sensor_pub, **self._writers}
        self._graph_readers = graph_readers(self, self._gated)

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._startup_deadline = time.monotonic() + p['startup_timeout']
        self._ready_since: float | None = None
        self._startup_timer = self.create_timer(0.02, self._try_start, clock=steady)
        if p['lockstep']:
            self._loop_timer = self.create_timer(
                min(0.05, p['lockstep_timeout'] / 4), self._lockstep_watchdog, clock=steady
            )
        else:
            self._loop_timer = self.create_timer(self._dt, self._on_tick, clock=steady)
            self._loop_timer.cancel()
        mode = 'lockstep' if p['lockstep'] else 'real time'
        self.get_logger().info(
            f'plant: {p["sample_rate"]:g} Hz, {mode}, seed {p["seed"]}, '
            f'speed profile {p["speed_profile"]}, duration {p["duration"]:g} s'
        )

    # -- parameters -------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        ro = {'read_only': True}
        self._params = {
            'sample_rate': declare(
                self,
                'sample_rate',
                100.0,
                'Sample rate [Hz]',
                value_range=float_range(1.0, 5000.0),
                **ro,
            ),
            'lockstep': declare(
                self,
                'lockstep',
                False,
                'Advance only when the answering command arrives; publish /clock',
                **ro,
            ),
            'lockstep_timeout': declare(
                self,
                'lockstep_timeout',
                1.0,
                'Lockstep: wall time to wait for a command [s]',
                value_range=float_range(0.001, 60.0),
                **ro,
            ),
            'duration': declare(
                self,
                'duration',
                0.0,
                'Simulated time to run, then exit; 0 runs until shut down [s]',
                value_range=float_range(0.0, 1e6),
                **ro,
            ),
            'seed': declare(
                self, 'seed', 0, 'Noise seed', value_range=int_range(0, 2**31 - 1), **ro
            ),
            'gust_intensity': declare(
                self,
                'gust_intensity',
                _default_noise().gust,
                'Continuous gust intensity V (1 = 6 ft/s rms gust)',
                value_range=float_range(0.0, 1e3),
                **ro,
            ),
            'sensor_noise_intensity': declare(
                self,
                'sensor_noise_intensity',
                _default_noise().sensor,
                'Continuous sensor-noise intensity W [g^2 s]',
                value_range=float_range(0.0, 1e3),
                **ro,
            ),
            'plant_model': declare(
                self,
                'plant_model',
                'reduced',
                'Plant model: reduced (second-order, paper Section II) or full_order (typical '
                'section with unsteady aerodynamics and Section III augmentation)',
                constraints='reduced or full_order',
                **ro,
            ),
            'configuration': declare(
                self,
                'configuration',
                1,
                'Full-order model: stores configuration 1, 2 or 3 (see docs/full-order-model.md)',
                value_range=int_range(1, 3),
                **ro,
            ),
            'variation': declare(
                self,
                'variation',
                0.0,
                'Fractional plant-parameter variation (see flutter_core.flight)',
                value_range=float_range(-0.5, 0.5),
                **ro,
            ),
            'speed_profile': declare(
                self,
                'speed_profile',
                'constant',
                'Speed schedule: constant or ramp',
                **ro,
                constraints='one of: constant, ramp',
            ),
            'speed_ratio': declare(
                self,
                'speed_ratio',
                1.3,
                'Constant V/Vf [-]',
                value_range=float_range(0.0, 3.0),
                **ro,
            ),
            'ramp_start_ratio': declare(
                self,
                'ramp_start_ratio',
                0.9,
                'Ramp: initial V/Vf',
                value_range=float_range(0.0, 3.0),
                **ro,
            ),
            'ramp_end_ratio': declare(
                self,
                'ramp_end_ratio',
                1.3,
                'Ramp: final V/Vf',
                value_range=float_range(0.0, 3.0),
                **ro,
            ),
            'ramp_duration': declare(
                self,
                'ramp_duration',
                20.0,
                'Ramp: duration [s]',
                value_range=float_range(0.0, 1e4),
                **ro,
            ),
            'ramp_start_time': declare(
                self,
                'ramp_start_time',
                0.0,
                'Ramp: start time [s]',
                value_range=float_range(0.0, 1e4),
                **ro,
            ),
            'lockstep_supervisor_gate': declare(
                self,
                'lockstep_supervisor_gate',
                False,
                'Lockstep: also wait for the supervisor status answering each sample',
                **ro,
            ),
            'loss_action': declare(
                self,
                'loss_action',
                'hold',
                'On deadline misses: hold the last command, or zero it once the controller is lost',
                **ro,
                constraints='hold or zero',
            ),
            'actuator_limit': declare(
                self,
                'actuator_limit',
                0.1,
                'Aileron limit [rad]: the plant clamps every command to +/- this, whatever the '
                'STR sent (the STR has its own limit, the same by default)',
                value_range=float_range(1e-6, 1.0),
                **ro,
            ),
            'loss_after_samples': declare(
                self,
                'loss_after_samples',
                10,
                'Consecutive misses that declare the controller lost',
                value_range=int_range(1, 100000),
                **ro,
            ),
            'supervisor_loss_samples': declare(
                self,
                'supervisor_loss_samples',
                10,
                'Lockstep: consecutive samples without the supervisor status after which the '
                'supervisor is taken as gone and lockstep stops waiting for it',
                value_range=int_range(1, 100000),
                **ro,
            ),
            'structural_limit': declare(
                self,
                'structural_limit',
                DEFAULT_STRUCTURAL_LIMIT,
                'Structural limit on |y| [g]: a sample beyond it (or a non-finite y) declares '
                'the run diverged, and the plant stops and exits with EXIT_DIVERGED (3); '
                '0 = no limit',
                value_range=float_range(0.0, 1e6),
                **ro,
            ),
            'wait_for_subscribers': declare(
                self,
                'wait_for_subscribers',
                1,
                'Sensor subscribers to wait for before sample 0',
                value_range=int_range(0, 100),
                **ro,
            ),
            'startup_settle': declare(
                self,
                'startup_settle',
                0.3,
                'Wall time between seeing all subscribers and sending sample 0: lets the '
                'discovery of the other topics settle [s]',
                value_range=float_range(0.0, 10.0),
                **ro,
            ),
            'startup_timeout': declare(
                self,
                'startup_timeout',
                30.0,
                'Give up waiting for subscribers after this [s]',
                value_range=float_range(0.0, 600.0),
                **ro,
            ),
            'latency_log': declare(
                self,
                'latency_log',
                '',
                'If set: write per-sample timing to this .npz at exit',
                **ro,
            ),
        }
        if self._params['speed_profile'] not in ('constant', 'ramp'):
            raise ValueError(
                f"speed_profile must be 'constant' or 'ramp', not {self._params['speed_profile']!r}"
            )
        if self._params['plant_model'] not in ('reduced', 'full_order'):
            raise ValueError(
                f"plant_model must be 'reduced' or 'full_order', "
                f'not {self._params["plant_model"]!r}'
            )
        if self._params['loss_action'] not in ('hold', 'zero'):
            raise ValueError(
                f"loss_action must be 'hold' or 'zero', not {self._params['loss_action']!r}"
            )

    def _speed_at(self, t: float) -> float:
        p = self._params
        if p['speed_profile'] == 'constant':
            return p['speed_ratio']
        return ramp_speed_ratio(
            t,
            start=p['ramp_start_ratio'],
            end=p['ramp_end_ratio'],
            duration=p['ramp_duration'],
            t0=p['ramp_start_time'],
        )

    # -- start-up ---------------------------------------------------------------------------
    def _try_start(self) -> None:
        wanted = self._params['wait_for_subscribers']
        # The STR and the supervisor subscribe to the sensor only once their own writers
        # reach every reader (flutter_node_common.readers): a full sensor count means the
        # whole graph is connected. The plant's other per-sample writers are checked here.
        short = shortfall(
            self._gated,
            {**self._expected_readers, MODAL_SENSOR.name: wanted},
            named=self._reader_nodes,
            graph=self._graph_readers,
            namespace=self.get_namespace(),
        )
        ready = not short
        now = time.monotonic()
        if not ready and now < self._startup_deadline:
            self._ready_since = None
            return
        if ready:
            # Matching is seen here before the far side has matched too: let discovery settle,
            # or sample 0 may reach a reader that does not know this writer yet.
            self._ready_since = self._ready_since or now
            if now - self._ready_since < self._params['startup_settle']:
                return
        if not ready:
            self.get_logger().warning(
                f'starting without all subscribers after {self._params["startup_timeout"]:g} s:'
                f' {describe_shortfall(short)}'
            )
        self._startup_timer.cancel()
        self._started = True
        self._publish_condition(force=True)
        self._publish_sample(self._plant.output)
        crossing = self._limit.check(0, 0.0, self._plant.output)
        if crossing is not None:  # every sample obeys the rule, the first one too
            self._diverge(crossing)
            return
        if not self._params['lockstep']:
            self._loop_timer.reset()

    # -- the loop ---------------------------------------------------------------------------
    def _on_command(self, msg: AileronCommand) -> None:
        if not self._started or self._finished:
            return
        if self._timing is not None:
            self._timing.answered(msg.sample_sequence, time.monotonic_ns())
        refusal = self._auth.check(AILERON_COMMAND.name, msg)
        if refusal is not None:
            self._refused_commands += 1
            self._log_refusal(AILERON_COMMAND.name, refusal.value, msg.auth.sender)
            return
        applied = float(msg.applied)
        if not np.isfinite(applied):
            self.get_logger().error(f'non-finite command for sample {msg.sample_sequence} ignored')
        refused_before = self._latch.refused_commands
        self._latch.offer(msg.sample_sequence, applied, newest_published=self._index)
        if self._latch.refused_commands > refused_before:
            self._log_refusal(AILERON_COMMAND.name, f'sample {msg.sample_sequence}', 'str')
        self._advance_if_answered()

    def _log_refusal(self, channel: str, reason: str, sender: str) -> None:
        total = self._refused_commands + self._refused_messages + self._latch.refused_commands
        if total <= _LOGGED_REFUSALS:  # then the counts in plant_status tell the rest
            self.get_logger().error(
                f'refused {channel} message ({reason}, sender {sender or "(none)"!r}); '
                f'{total} refused so far'
            )

    def _on_supervisor_status(self, msg: SupervisorStatus) -> None:
        refusal = self._auth.check(SUPERVISOR_STATUS.name, msg)
        if refusal is not None:
            self._refused_messages += 1
            self._log_refusal(SUPERVISOR_STATUS.name, refusal.value, msg.auth.sender)
            return
        self._supervisor_done = max(self._supervisor_done, int(msg.sample_index))
        self._advance_if_answered()

    def _advance_if_answered(self) -> None:
        if not self._params['lockstep'] or not self._started or self._finished:
            return
        supervisor_ready = not self._gate_on_supervisor or self._supervisor_done >= self._index
        if supervisor_ready and self._latch.has_answer(self._index):
            self._advance()

    def _on_tick(self) -> None:
        if self._timing is not None:
            self._timing.tick(time.monotonic_ns())
        self._advance()

    def _lockstep_watchdog(self) -> None:
        # Once the controller is declared lost, stop waiting the full timeout per sample.
        timeout = 0.0 if self._latch.controller_lost else self._params['lockstep_timeout']
        if (
            self._started
            and not self._finished
            and time.monotonic() - self._waiting_since > timeout
        ):
            self._advance()

    def _advance(self) -> None:
        """Apply the command answering the last sample, step the plant, publish the next y."""
        if self._finished:
            return
        if self._gate_on_supervisor and self._supervisor_done < self._index:
            self._supervisor_misses += 1
            if self._supervisor_misses >= self._params['supervisor_loss_samples']:
                self._gate_on_supervisor = False  # the supervisor is gone: stop waiting for it
                self.get_logger().error('no supervisor status: lockstep no longer waits for it')
        elif self._gate_on_supervisor:
            self._supervisor_misses = 0
        misses_before = self._latch.deadline_misses
        u = self._latch.take(self._index)
        missed = self._latch.deadline_misses > misses_before
        if missed and self._latch.deadline_misses <= 5:
            zeroing = self._latch.controller_lost and self._latch.loss_action is LossAction.ZERO
            self.get_logger().warning(
                f'no command for sample {self._index}: '
                f'{"zeroing" if zeroing else "holding"} u = {u:+.4f}'
            )
        t = (self._index + 1) * self._dt
        if self._params['duration'] > 0.0 and t > self._params['duration'] + 1e-9:
            self._finish()
            return
        self._release_if_due(self._index + 1)
        y = self._plant.advance(u)
        condition = FlightCondition(speed_ratio=self._speed_at(t), stores=self._condition.stores)
        if condition != self._condition:
            self._condition = condition
            self._plant.set_condition(condition)
        self._publish_sample(y)
        crossing = self._limit.check(self._index, self._index * self._dt, y)
        if crossing is not None:
            self._diverge(crossing)
            return
        self._publish_condition()
        rate = max(1, round(self._params['sample_rate']))
        if missed or self._index % rate == 0:
            self._publish_status()

    def _publish_sample(self, y: float) -> None:
        self._index += 1
        stamp = self._stamp()
        msg = ModalSensorSample(sequence=self._index, y=float(y))
        msg.header.stamp = stamp
        msg.header.frame_id = 'flutter_mode'
        if self._timing is not None:
            self._timing.published(self._index, time.monotonic_ns())
        self._waiting_since = time.monotonic()
        self._sensor_pub.publish(msg)
        if self._clock_pub is not None:  # after the sample: the STR must not wait for it
            self._clock_pub.publish(ClockMsg(clock=stamp))
        if self._structure_pub is not None:  # truth for analysis, last: off the loop's path
            self._publish_structure(stamp)

    def _publish_structure(self, stamp: TimeMsg) -> None:
        msg = StructuralState(sample_index=self._index, **self._plant.structure)
        msg.header.stamp = stamp
        msg.header.frame_id = 'typical_section'
        self._structure_pub.publish(msg)

    def _stamp(self):
        if self._params['lockstep']:
            return seconds_to_time(max(self._index, 0) * self._dt)
        return self.get_clock().now().to_msg()

    def _publish_condition(self, *, force: bool = False) -> None:
        rate = max(1, round(self._params['sample_rate']))
        # 0.001 of V/Vf: a ramp is seen in fine steps, so the supervisor can time its switch.
        changed = self._condition_changed or (
            abs(self._condition.speed_ratio - self._published_condition_speed) >= 1e-3
        )
        if not (force or changed or self._index % rate == 0):
            return
        # The full-order plant's second-order fit costs ~10 ms: refit at 1 Hz and on changes
        # of configuration only, not on every small speed step of a ramp.
        if (
            self._model_name == 'reduced'
            or force
            or self._condition_changed
            or self._index - self._truth_index >= rate
        ):
            self._truth = self._plant.model
            self._truth_index = self._index
        model = self._truth
        noise = self._plant.noise
        msg = FlightConditionMsg(
            sample_index=max(self._index, 0),
            speed_ratio=float(self._condition.speed_ratio),
            stores=_STORES_TO_MSG[self._condition.stores],
            plant_model=self._model_name,
            a=[model.a1, model.a2],
            b=[model.b0, model.b1],
            c=[model.c1, model.c2],
            dt=self._dt,
            gust_intensity=float(noise.gust),
            sensor_noise_intensity=float(noise.sensor),
        )
        msg.header.stamp = self._stamp()
        self._condition_pub.publish(msg)
        self._published_condition_speed = self._condition.speed_ratio
        self._condition_changed = False

    def _publish_status(self) -> None:
        crossing = self._limit.crossing
        msg = PlantStatus(
            sample_index=max(self._index, 0),
            deadline_misses=self._latch.deadline_misses,
            late_commands=self._latch.late_commands,
            holding_command=self._latch.consecutive_misses > 0,
            loss_action=self._latch.loss_action.value,
            applied_command=self._latch.applied,
            structural_limit=float(self._limit.limit),
            diverged=crossing is not None,
            divergence_sample=-1 if crossing is None else crossing.sample,
            divergence_time=float('nan') if crossing is None else crossing.time,
            refused_commands=self._refused_commands + self._latch.refused_commands,
            clamped_commands=self._latch.clamped_commands,
            refused_messages=self._refused_messages,
        )
        msg.header.stamp = self._stamp()
        self._status_pub.publish(msg)

    def _on_stores_release(self, msg: StoresReleaseEvent) -> None:
        refusal = self._auth.check(STORES_RELEASE.name, msg)
        if refusal is not None:
            self._refused_messages += 1
            self._log_refusal(STORES_RELEASE.name, refusal.value, msg.auth.sender)
            return
        if self._release_sample is not None:
            return  # a repeated (latched) event
        self._release_sample = int(msg.sample_index)
        if self._release_sample <= self._index:
            self._late_events += 1
            self.get_logger().warning(
                f'stores release for sample {self._release_sample} arrived at sample '
                f'{self._index}: applied late'
            )
        self.get_logger().info(f'stores release from sample {self._release_sample} ({msg.reason})')

    def _release_if_due(self, next_index: int) -> None:
        """Switch to the released plant before producing the sample the event names."""
        if (
            self._release_sample is None
            or next_index < self._release_sample
            or self._condition.stores is StoresConfiguration.RELEASED
        ):
            return
        released = FlightCondition(
            speed_ratio=self._condition.speed_ratio, stores=StoresConfiguration.RELEASED
        )
        try:
            self._plant.set_condition(released)
        except FlutterCoreError as error:  # e.g. a full-order configuration with no release
            self.get_logger().error(f'stores release ignored: {error}')
            self._release_sample = None
            return
        self._condition = released
        self._condition_changed = True  # publish it with the sample

    # -- divergence and shutdown ------------------------------------------------------------
    def _diverge(self, crossing: Divergence) -> None:
        """The wing failed: say so, and end the run the way a finite duration ends it."""
        self.exit_code = EXIT_DIVERGED
        self.get_logger().error(
            f'DIVERGED: |y| = {abs(crossing.y):.4g} g at sample {crossing.sample} '
            f'(t = {crossing.time:.4f} s) is beyond the structural limit of '
            f'{self._limit.limit:g} g; the run stops here'
        )
        self._finish()  # publishes the PlantStatus with the divergence first

    def _finish(self) -> None:
        self._finished = True
        self._loop_timer.cancel()  # no tick (nor timing entry) after the last sample
        self._publish_status()
        self.get_logger().info(
            f'finished {self._index + 1} samples; deadline misses {self._latch.deadline_misses}, '
            f'late commands {self._latch.late_commands}, failed writes '
            f'{", ".join(f"{topic} {n}" for topic, n in self.failed_writes().items())}'
        )
        # A short lockstep run ends before a slow reader (the recorder) has every sample, and
        # what a reliable writer still holds when its process exits is lost (seen: 162 of 301
        # samples in the bag). Wait for the acknowledgements while rclpy still runs.
        wait_for_acknowledgements((self._sensor_pub, *self._writers.values()), self.get_logger())
        rclpy.try_shutdown()

    @property
    def timing_log(self) -> TimingLog | None:
        """The ``latency_log`` timing being recorded; None when no log was asked for."""
        return self._timing

    def failed_writes(self) -> dict[str, int]:
        """Writes that rcl failed so far, per topic (its last name element)."""
        pubs = (self._sensor_pub, self._condition_pub, self._status_pub)
        pubs += tuple(p for p in (self._structure_pub, self._clock_pub) if p is not None)
        return {p.topic_name.rsplit('/', 1)[-1]: p.failures for p in pubs}

    def close(self) -> None:
        """Write the timing log, if asked for."""
        if self._timing is not None:
            if self._timing.dropped:
                self.get_logger().warning(
                    f'latency_log full: {self._timing.dropped} entries beyond its '
                    f'{self._timing.capacity} samples not recorded'
                )
            self._timing.save(
                Path(self._params['latency_log']),
                deadline_misses=self._latch.deadline_misses,
                samples=self._index + 1,
            )


def _default_noise() -> NoiseIntensities:
    from flutter_core import DEFAULT_NOISE  # noqa: PLC0415 - keeps the default in one place

    return DEFAULT_NOISE


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run flutter_plant_node plant``."""
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
