"""Supervisor node: the emulated flight-management side of the flutter loop.

* stores release, on a schedule (``stores_release_time``) or on request (``release_stores``
  service): publishes a StoresReleaseEvent, which the plant (coefficients change) and the STR
  (beta schedule) act on;
* mode switch: asks the STR for ADAPTIVE mode once V/Vf reaches ``adaptive_onset_speed_ratio``;
* divergence and controller-loss watch: publishes ``/diagnostics`` at 1 Hz and on change;
* relays the STR's fallback (``AileronCommand.fallback``) and the plant's structural-limit
  verdict (``PlantStatus.diverged``) as events and in ``/diagnostics``.

Every action is published as a SupervisorEvent. The parameters are read-only: they are read
once at start-up, so a set at run time would report success and change nothing.

Bad input never ends the node: a ``flight_condition`` field it cannot use (a non-finite or
negative ``speed_ratio``, a ``dt`` outside the plant's 1/5000 to 1 s) is ignored, counted and
logged once (``watch.usable_*``), and a failed write on any of its topics is counted
(``failed_writes`` in ``/diagnostics``) and logged, throttled (``GuardedPublisher``). A
stores release whose write failed is not taken as done: a scheduled one is sent again with
the next sample, a requested one is answered "not accepted".

**A restarted plant** starts its sample indices again at 0. One plant's index on a topic
never goes back, so a ``modal_sensor``, ``flight_condition`` or ``plant_status`` index below
the last one on the same topic is a new plant (``watch.PlantRestarts``). The supervisor
takes it up at once, from that message on: it is logged and counted (``plant_restarts``), the
status answers the new plant's samples, a switch not yet requested of the STR is timed again
from the new plant's flight conditions, and the plant's refusal counts add up over the
plants. What happened to the flight stays done: a stores release already sent and a
mode switch already requested are not repeated, and a divergence verdict stays.

**A restarted STR** starts in its start-up mode (FIXED_GAIN in the scenarios). Once the STR
has answered in ADAPTIVE, a FIXED_GAIN command is a new STR (in a secured run nobody else can
switch it back). The supervisor logs it and times the adaptive switch again, as for the first
STR: ``event_lead_samples`` after that command when V/Vf is at the onset already, else from
the flight conditions. The restarted STR thus answers in fixed gain first, while its estimator
takes the new samples, and is switched by the same checked request as the first.
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from flutter_msgs.msg import (
    AileronCommand,
    FlightCondition,
    ModalSensorSample,
    PlantStatus,
    StoresReleaseEvent,
    SupervisorEvent,
    SupervisorStatus,
)
from flutter_msgs.srv import ReleaseStores, SetControllerMode
from flutter_node_common.authentication import KeystoreError
from flutter_node_common.dds_profile import WATCH_PROFILE
from flutter_node_common.graph import (
    AILERON_COMMAND,
    DIAGNOSTICS_TOPIC,
    FLIGHT_CONDITION,
    MODAL_SENSOR,
    PLANT_STATUS,
    RELEASE_STORES_SERVICE,
    SET_CONTROLLER_MODE_SERVICE,
    STORES_RELEASE,
    SUPERVISOR_EVENTS,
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
    ReaderGate,
    declare_expected_reader_nodes,
    declare_expected_readers,
)
from flutter_node_common.runtime import run_node
from flutter_supervisor.intrusion import EXPECTED_PUBLISHERS, Endpoint, IntrusionWatch
from flutter_supervisor.watch import (
    CumulativeCount,
    DivergenceReport,
    Edge,
    FlagEdges,
    Health,
    LoopWatch,
    PlantRestarts,
    RefusedInputs,
    release_sample,
    usable_sample_time,
    usable_speed_ratio,
)

__all__ = ['SupervisorNode', 'main']


#: Period of the intrusion watch's look at the graph [s] (wall clock). The goal is a report
#: within one second of the intruder; DDS discovery takes most of it (docs/security.md).
INTRUSION_PERIOD_S = 0.25
#: Wall time after which an unanswered mode-switch request is sent again [s]. A flood of
#: requests on the STR's service (a rogue's, docs/security.md) can push ours out of the
#: service's queue; the status stays held for the switch, so without a resend lockstep stalls.
MODE_REQUEST_RETRY_S = 0.5
#: Largest sample index the supervisor's outputs can carry: ``SupervisorStatus``'s
#: ``mode_switch_sample`` is int64, ``StoresReleaseEvent.sample_index`` and the responses'
#: indices uint64. A message index near 2**64 (no plant gets there: 5.8e9 years at 100 Hz)
#: must not time a switch or a release beyond them, or the write raises and ends the node.
SWITCH_SAMPLE_MAX = 2**63 - 1
RELEASE_SAMPLE_MAX = 2**64 - 1


class SupervisorNode(LoggedParameterChanges, Node):
    """Stores release, controller-mode management and health of the flutter loop."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('supervisor', **kwargs)  # type: ignore[arg-type]
        # Read-only: every value is cached here, and nothing would apply a later set. The
        # ranges refuse NaN and infinities at start-up, with the reason.
        ro = {'read_only': True}
        self._release_time = declare(
            self,
            'stores_release_time',
            -1.0,
            'Release the stores at this simulated time [s]; negative = only on request',
            value_range=float_range(-1.0e6, 1.0e6),
            **ro,
        )
        self._onset_ratio = declare(
            self,
            'adaptive_onset_speed_ratio',
            1.0,
            'Switch the STR to adaptive when V/Vf reaches this; 0 = never',
            value_range=float_range(0.0, 3.0),
            **ro,
        )
        self._watch = LoopWatch(
            window=declare(
                self,
                'watch_window_samples',
                100,
                'Samples in the divergence-watch window',
                value_range=int_range(1, 100000),
                **ro,
            ),
            rms_y_limit=declare(
                self,
                'divergence_rms_y',
                0.5,
                'Rms y over the window that counts as divergence [g]',
                value_range=float_range(0.0, 1e6),
                **ro,
            ),
            saturation_limit=declare(
                self,
                'divergence_saturation',
                0.5,
                'Share of saturated commands that counts as divergence',
                value_range=float_range(0.0, 1.0),
                **ro,
            ),
            loss_after=declare(
                self,
                'controller_loss_samples',
                10,
                'Sensor samples without a command that declare the STR lost',
                value_range=int_range(1, 100000),
                **ro,
            ),
        )
        self._lead = declare(
            self,
            'event_lead_samples',
            50,
            'Samples ahead of its effective sample that an event is sent; keeps lockstep '
            'runs deterministic while transport takes less than this',
            value_range=int_range(1, 100000),
            **ro,
        )
        self._sample_index = 0
        self._dt = 0.01
        self._fallback = FlagEdges()  # the STR's health monitor has the law on its fallback
        self._divergence = DivergenceReport()
        self._refused = RefusedInputs()
        self._last_condition: tuple[int, float] | None = None  # (sample index, V/Vf)
        self._switch_sample: int | None = None  # effective sample of the adaptive switch
        self._switch_failed = False
        self._held_sample: ModalSensorSample | None = None
        self._speed_ratio = 0.0
        self._stores_released = False
        self._str_mode: int | None = None
        self._mode_request_pending = False
        self._mode_request_sent = 0.0  # time.monotonic() of the last request
        self._mode_future = None  # the request whose answer counts (a resend supersedes)
        self._mode_switched = False
        self._adaptive_seen = False  # the STR answered in ADAPTIVE since the last switch
        self._str_restarts = 0  # STRs seen back in fixed gain after an adaptive one
        self._health = Health.OK
        self._lost = False
        try:  # the keystore of a secured run: a bad one stops the supervisor at start
            self._auth = ControlAuth(
                'supervisor',
                declare_keystore(self),
                (AILERON_COMMAND.name, RELEASE_STORES_SERVICE),
                counter_floor=declare_counter_floor(self),
            )
        except KeystoreError as error:
            self.get_logger().fatal(f'supervisor cannot start: {error}')
            raise
        self._intrusions = IntrusionWatch(namespace=self.get_namespace())
        self._reported_refusals = 0  # refusals (ours and the plant's) already reported
        self._plant_refused = CumulativeCount()  # over every plant of the run
        self._restarts = PlantRestarts()

        # Guarded: a write that fails (a reader fallen behind blocks a RELIABLE writer, then
        # rcl fails the write) is counted and logged; unguarded it ended the node.
        def guarded(kind: type, spec: TopicSpec) -> GuardedPublisher:
            return GuardedPublisher(
                self.create_publisher(kind, spec.name, qos_for(spec)), self.get_logger()
            )

        self._release_pub = guarded(StoresReleaseEvent, STORES_RELEASE)
        self._event_pub = guarded(SupervisorEvent, SUPERVISOR_EVENTS)
        self._status_pub = guarded(SupervisorStatus, SUPERVISOR_STATUS)
        self._diagnostics_pub = guarded(DiagnosticArray, DIAGNOSTICS_TOPIC)
        # The sensor is taken only once the status and the events reach every reader.
        self._reader_gate = ReaderGate(
            self,
            {SUPERVISOR_STATUS.name: self._status_pub, SUPERVISOR_EVENTS.name: self._event_pub},
            declare_expected_readers(self),
            self._subscribe_to_sensor,
            named=declare_expected_reader_nodes(self),
        )
        self.create_subscription(
            AileronCommand, AILERON_COMMAND.name, self._on_command, qos_for(AILERON_COMMAND)
        )
        self.create_subscription(
            FlightCondition, FLIGHT_CONDITION.name, self._on_condition, qos_for(FLIGHT_CONDITION)
        )
        # From construction, not behind the reader gate: the plant counts this reader before
        # its sample 0 (flutter_bringup.wiring), and its divergence verdict must not be missed.
        self.create_subscription(
            PlantStatus, PLANT_STATUS.name, self._on_plant_status, qos_for(PLANT_STATUS)
        )
        self.create_service(ReleaseStores, RELEASE_STORES_SERVICE, self._on_release_request)
        self._mode_client = self.create_client(SetControllerMode, SET_CONTROLLER_MODE_SERVICE)
        self.create_timer(1.0, self._publish_diagnostics)  # node clock: sim time in lockstep
        # Retries a pending mode switch while the STR's service is still being discovered;
        # cancelled once the switch is settled, so it costs nothing in steady operation.
        self._retry_timer = self.create_timer(
            0.02, self._maybe_switch_mode, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        # Wall clock: an intruder is reported within INTRUSION_PERIOD_S, whatever sim time does.
        # Secured runs only: an unsecured graph is open by choice (tests drive it by hand).
        if self._auth.secured:
            self.create_timer(
                INTRUSION_PERIOD_S,
                self._watch_graph,
                clock=Clock(clock_type=ClockType.STEADY_TIME),
            )
        else:
            self.get_logger().warning('unsecured: control messages are neither signed nor checked')

    def _subscribe_to_sensor(self) -> None:
        self.create_subscription(
            ModalSensorSample, MODAL_SENSOR.name, self._on_sample, qos_for(MODAL_SENSOR)
        )

    def close(self) -> None:
        """Wait until the readers have the last status and events (rclpy still runs)."""
        wait_for_acknowledgements(
            (self._status_pub, self._event_pub, self._release_pub), self.get_logger()
        )

    # -- inputs -----------------------------------------------------------------------------
    def _on_sample(self, msg: ModalSensorSample) -> None:
        self._plant_index(MODAL_SENSOR.name, msg.sequence)
        self._sample_index = msg.sequence
        self._watch.on_sample(msg.y)
        if self._release_time >= 0.0 and not self._stores_released:
            scheduled = release_sample(self._release_time, self._dt)
            if msg.sequence >= scheduled - self._lead:
                self._release(
                    StoresReleaseEvent.SOURCE_SCHEDULE,
                    f'scheduled at t = {self._release_time:g} s',
                    effective_sample=min(max(scheduled, msg.sequence + 1), RELEASE_SAMPLE_MAX),
                )
        self._check_health()
        if self._awaiting_switch():
            # In lockstep the plant waits for this status: holding it until the STR has
            # acknowledged the switch makes the switch land on the requested sample.
            self._held_sample = msg
        else:
            self._publish_status(msg)

    def _awaiting_switch(self) -> bool:
        return (
            self._switch_sample is not None
            and not self._mode_switched
            and not self._switch_failed
            and self._str_mode in (None, AileronCommand.MODE_FIXED_GAIN)
        )

    def _publish_status(self, sample: ModalSensorSample) -> None:
        status = SupervisorStatus(
            sample_index=sample.sequence,
            health=int(self._level()),
            rms_y=self._watch.rms_y,
            saturation_fraction=self._watch.saturation_fraction,
            controller_lost=self._watch.controller_lost,
            stores_released=self._stores_released,
            mode_switch_sample=-1 if self._switch_sample is None else self._switch_sample,
        )
        status.header.stamp = sample.header.stamp
        self._status_pub.publish(self._auth.sign(SUPERVISOR_STATUS.name, status))

    def _on_command(self, msg: AileronCommand) -> None:
        if self._auth.check(AILERON_COMMAND.name, msg) is not None:
            return  # not the STR's: counted, reported by _watch_graph; not fed to the watch
        self._watch.on_command(msg.saturated)
        self._str_mode = msg.mode
        if msg.mode == AileronCommand.MODE_ADAPTIVE:
            self._adaptive_seen = True
        elif msg.mode == AileronCommand.MODE_FIXED_GAIN and self._adaptive_seen:
            self._take_up_restarted_str(msg.sample_sequence)
        edge = self._fallback.update(msg.fallback)
        if edge is Edge.RAISED:
            self._event(
                SupervisorEvent.ACTION_STR_FALLBACK,
                f'STR on its fallback law from its command for sample {msg.sample_sequence}',
            )
            self._publish_diagnostics()
        elif edge is Edge.CLEARED:
            self._event(
                SupervisorEvent.ACTION_STR_RESUMED,
                f'STR back on its estimate from its command for sample {msg.sample_sequence}',
            )
            self._publish_diagnostics()
        self._maybe_switch_mode()

    def _on_condition(self, msg: FlightCondition) -> None:
        if self._plant_index(FLIGHT_CONDITION.name, msg.sample_index):
            self._last_condition = None  # the old plant's: no rate across two plants
        # A field it cannot use is ignored (the rest of the message still counts), counted in
        # /diagnostics and logged the first time.
        if usable_sample_time(msg.dt):
            self._dt = msg.dt
        else:
            self._refuse('dt', msg.dt, msg.sample_index)
        if not usable_speed_ratio(msg.speed_ratio):
            self._refuse('speed_ratio', msg.speed_ratio, msg.sample_index)
            return  # the switch timing needs the speed
        self._speed_ratio = msg.speed_ratio
        if self._onset_ratio > 0.0 and self._switch_sample is None:
            self._switch_sample = self._onset_sample(msg.sample_index, msg.speed_ratio)
        self._last_condition = (msg.sample_index, msg.speed_ratio)
        self._maybe_switch_mode()

    def _refuse(self, name: str, value: float, index: int) -> None:
        if self._refused.refuse(name):
            self.get_logger().warning(
                f'flight_condition {name} = {value!r} at sample {index} ignored: not a usable '
                f'value (further ones are counted in /diagnostics, refused_inputs)'
            )

    def _on_plant_status(self, msg: PlantStatus) -> None:
        new_plant = self._plant_index(PLANT_STATUS.name, msg.sample_index)
        self._plant_refused.update(
            int(msg.refused_commands) + int(msg.refused_messages), new_plant=new_plant
        )
        report = self._divergence
        if not report.on_status(
            msg.diverged, msg.divergence_sample, msg.divergence_time, msg.structural_limit
        ):
            return
        detail = (
            f'DIVERGED: the plant crossed its structural limit of {report.limit:g} g at '
            f'sample {report.sample} (t = {report.time:.4f} s)'
        )
        self.get_logger().error(detail)
        self._event(SupervisorEvent.ACTION_DIVERGED, detail, sample=report.sample)
        self._publish_diagnostics()

    # -- plant restarts ---------------------------------------------------------------------
    def _plant_index(self, topic: str, index: int) -> bool:
        """Note a plant message's index; True when it is a restarted plant's first on ``topic``."""
        before = self._restarts.restarts
        new_plant = self._restarts.observe(topic, index)
        if self._restarts.restarts > before:
            self._take_up_restart(topic, index)
        return new_plant

    def _take_up_restart(self, topic: str, index: int) -> None:
        """The plant restarted: its samples count from 0 again (rule in the module docstring)."""
        self._last_condition = None
        self._held_sample = None  # the old plant's sample: nobody waits for its status now
        timed_again = self._switch_sample is not None and not (
            self._mode_request_pending or self._mode_switched or self._switch_failed
        )
        if timed_again:  # a sample of the old plant's count: timed again from the new one's
            self._switch_sample = None
        self.get_logger().warning(
            f'plant restarted ({self._restarts.restarts} so far): {topic} index {index} is '
            f'below the last one; taking up the new plant from here'
            + ('; the adaptive switch is timed again' if timed_again else '')
        )
        self._publish_diagnostics()

    def _take_up_restarted_str(self, sample: int) -> None:
        """The STR answers in fixed gain after it was adaptive: a restarted STR, switch it again."""
        self._str_restarts += 1
        self._adaptive_seen = False
        self._mode_switched = self._switch_failed = self._mode_request_pending = False
        self._mode_future = None
        at_onset = 0.0 < self._onset_ratio <= self._speed_ratio
        self._switch_sample = sample + self._lead if at_onset else None
        self.get_logger().warning(
            f'STR back in FIXED_GAIN at sample {sample} after ADAPTIVE (restarted, '
            f'{self._str_restarts} so far): the adaptive switch is timed again'
            + (f', for sample {self._switch_sample}' if at_onset else '')
        )
        if self._onset_ratio > 0.0:
            self._retry_timer.reset()  # cancelled once the first switch was settled

    def _onset_sample(self, index: int, speed_ratio: float) -> int | None:
        """The sample at which V reaches the onset speed, once it is known well enough ahead.

        Computed from the content of flight-condition messages only (not from when they
        arrive), so the switch lands on the same sample in every lockstep run. None, too, for
        a sample beyond :data:`SWITCH_SAMPLE_MAX`: the status could not carry it.
        """
        onset = self._onset_after(index, speed_ratio)
        return None if onset is None or onset > SWITCH_SAMPLE_MAX else onset

    def _onset_after(self, index: int, speed_ratio: float) -> int | None:
        if speed_ratio >= self._onset_ratio:
            return index + self._lead
        if self._last_condition is None or index <= self._last_condition[0]:
            return None
        rate = (speed_ratio - self._last_condition[1]) / (index - self._last_condition[0])
        if rate <= 0.0:
            return None
        steps = (self._onset_ratio - speed_ratio) / rate
        if not steps <= self._lead:  # also an infinite step count from a vanishing rate
            return None
        return index + math.ceil(steps - 1e-9)

    # -- stores release ---------------------------------------------------------------------
    def _on_release_request(
        self, request: ReleaseStores.Request, response: ReleaseStores.Response
    ) -> ReleaseStores.Response:
        refusal = self._auth.check(RELEASE_STORES_SERVICE, request)
        if refusal is not None:
            response.accepted = False
            response.sample_index = self._sample_index
            response.message = f'refused: {refusal.value}'
            return response
        if self._stores_released:
            response.accepted = False
            response.sample_index = self._sample_index
            response.message = 'stores already released'
            return response
        effective = min(self._sample_index + self._lead, RELEASE_SAMPLE_MAX)
        if not self._release(
            StoresReleaseEvent.SOURCE_REQUEST,
            request.reason or 'requested',
            effective_sample=effective,
        ):
            response.accepted = False
            response.sample_index = self._sample_index
            response.message = 'the stores release could not be sent (write failed)'
            return response
        response.accepted = True
        response.sample_index = effective
        response.message = f'stores release from sample {effective}'
        return response

    def _release(self, source: int, reason: str, *, effective_sample: int) -> bool:
        """Send the release; False when its write failed (then it is not taken as done)."""
        event = StoresReleaseEvent(sample_index=effective_sample, source=source, reason=reason)
        event.header.stamp = self.get_clock().now().to_msg()
        if not self._release_pub.publish(self._auth.sign(STORES_RELEASE.name, event)):
            return False
        self._stores_released = True
        self._event(
            SupervisorEvent.ACTION_STORES_RELEASE,
            f'stores release from sample {effective_sample}: {reason}',
        )
        return True

    # -- mode management --------------------------------------------------------------------
    def _maybe_switch_mode(self) -> None:
        if self._onset_ratio <= 0.0 or self._mode_switched or self._switch_failed:
            self._retry_timer.cancel()
            return
        if (
            self._switch_sample is None
            or self._mode_switched
            or self._str_mode != AileronCommand.MODE_FIXED_GAIN
            or not self._mode_client.service_is_ready()
        ):
            return
        if self._mode_request_pending:
            if time.monotonic() - self._mode_request_sent < MODE_REQUEST_RETRY_S:
                return
            # The same switch again (idempotent for the STR), under a new counter.
            self.get_logger().warning(
                f'mode switch unanswered after {MODE_REQUEST_RETRY_S:g} s: sending it again',
                throttle_duration_sec=5.0,
            )
        self._mode_request_pending = True
        self._mode_request_sent = time.monotonic()
        request = SetControllerMode.Request(
            mode=AileronCommand.MODE_ADAPTIVE, effective_sample=self._switch_sample
        )
        future = self._mode_client.call_async(self._auth.sign(SET_CONTROLLER_MODE_SERVICE, request))
        self._mode_future = future
        future.add_done_callback(self._on_mode_switched)

    def _on_mode_switched(self, future) -> None:
        if future is not self._mode_future or self._mode_switched:
            return  # a superseded request (its resend's answer counts), or already settled
        self._mode_request_pending = False
        response = future.result()
        if response is None or not response.success:
            detail = response.message if response is not None else 'no response'
            self.get_logger().error(f'mode switch failed: {detail}')
            self._switch_failed = True
            self._release_held_status()
            return
        self._mode_switched = True
        self._event(
            SupervisorEvent.ACTION_MODE_SWITCH,
            f'ADAPTIVE from sample {self._switch_sample} (V/Vf = {self._speed_ratio:.3f}'
            f'{", late" if response.late else ""})',
            mode=AileronCommand.MODE_ADAPTIVE,
        )
        self._release_held_status()

    def _release_held_status(self) -> None:
        if self._held_sample is not None:
            self._publish_status(self._held_sample)
            self._held_sample = None

    # -- intrusion watch --------------------------------------------------------------------
    def _watch_graph(self) -> None:
        """Report new unexpected publishers on the control topics, and new refusals."""
        for topic in EXPECTED_PUBLISHERS:
            infos = self.get_publishers_info_by_topic(self.resolve_topic_name(topic))
            endpoints = [
                Endpoint(i.node_name, i.node_namespace, bytes(i.endpoint_gid).hex()) for i in infos
            ]
            for intruder in self._intrusions.observe(topic, endpoints, time.monotonic()):
                detail = (
                    f'INTRUSION: unexpected publisher on {topic}: node '
                    f'{intruder.node_namespace.rstrip("/")}/{intruder.node_name} '
                    f'(gid {intruder.gid})'
                )
                self.get_logger().error(detail)
                self._event(SupervisorEvent.ACTION_INTRUSION, detail)
                self._publish_diagnostics()
        refused = self._refusals()
        if refused > self._reported_refusals:
            # One event per poll for the refusals since the last: each is counted in it
            # (a flood must not become a flood of events).
            detail = (
                f'INTRUSION: {refused - self._reported_refusals} control messages refused '
                f'({refused} in all; supervisor saw {self._auth.describe_refused()}; plant '
                f'refused {self._plant_refused.total})'
            )
            self._reported_refusals = refused
            self.get_logger().error(detail)
            self._event(SupervisorEvent.ACTION_INTRUSION, detail)
            self._publish_diagnostics()

    def _refusals(self) -> int:
        return self._auth.refused_total() + self._plant_refused.total

    def _failed_writes(self) -> int:
        pubs = (self._status_pub, self._event_pub, self._release_pub, self._diagnostics_pub)
        return sum(p.failures for p in pubs)

    # -- health -----------------------------------------------------------------------------
    def _check_health(self) -> None:
        lost = self._watch.controller_lost
        if lost != self._lost:
            self._lost = lost
            if lost:
                self._event(
                    SupervisorEvent.ACTION_CONTROLLER_LOST,
                    f'no command for {self._watch.samples_without_command} samples',
                )
            else:
                self._event(SupervisorEvent.ACTION_CONTROLLER_BACK, 'commands resumed')
        health = self._watch.health
        if health != self._health:
            was_diverging = self._health != Health.OK
            self._health = health
            if health != Health.OK and not was_diverging:
                self._event(SupervisorEvent.ACTION_DIVERGENCE, self._health_text())
            elif health == Health.OK:
                self._event(SupervisorEvent.ACTION_RECOVERED, self._health_text())
            self._publish_diagnostics()

    def _health_text(self) -> str:
        return (
            f'rms y {self._watch.rms_y:.3f} g, saturated '
            f'{100 * self._watch.saturation_fraction:.0f} %, '
            f'{"controller lost" if self._watch.controller_lost else "controller alive"}'
        )

    def _level(self) -> Health:
        """The loop's level: the watch's, at least WARN on fallback, ERROR once diverged."""
        level = self._health
        if self._fallback.state:
            level = max(level, Health.WARN)
        if self._divergence.diverged or self._intrusions.intruders or self._refusals():
            level = Health.ERROR
        return Health(level)

    def _diagnostic_message(self) -> str:
        parts = [self._health_text()]
        if self._fallback.state:
            parts.append('STR on its fallback law')
        if self._divergence.diverged:
            d = self._divergence
            parts.insert(0, f'DIVERGED at sample {d.sample} (t = {d.time:.4f} s)')
        if self._intrusions.intruders or self._refusals():
            parts.insert(
                0,
                f'INTRUSION: {self._intrusions.intruders} unexpected publishers, '
                f'{self._refusals()} control messages refused',
            )
        return '; '.join(parts)

    def _publish_diagnostics(self) -> None:
        d = self._divergence
        status = DiagnosticStatus(
            level=bytes([int(self._level())]),
            name='flutter_str: loop',
            hardware_id='flutter',
            message=self._diagnostic_message(),
            values=[
                KeyValue(key='rms_y_g', value=f'{self._watch.rms_y:.6g}'),
                KeyValue(key='saturation_fraction', value=f'{self._watch.saturation_fraction:.4f}'),
                KeyValue(key='controller_lost', value=str(self._watch.controller_lost)),
                KeyValue(key='str_fallback', value=str(self._fallback.state)),
                KeyValue(key='str_fallback_entries', value=str(self._fallback.raised)),
                KeyValue(key='diverged', value=str(d.diverged)),
                KeyValue(key='divergence_sample', value=str(-1 if d.sample is None else d.sample)),
                KeyValue(key='divergence_time', value=f'{d.time:.6g}'),
                KeyValue(key='refused_inputs', value=self._refused.describe()),
                KeyValue(key='speed_ratio', value=f'{self._speed_ratio:.4f}'),
                KeyValue(key='stores_released', value=str(self._stores_released)),
                KeyValue(key='sample_index', value=str(self._sample_index)),
                KeyValue(key='secured', value=str(self._auth.secured)),
                KeyValue(key='unexpected_publishers', value=str(self._intrusions.intruders)),
                KeyValue(key='refused_control_messages', value=str(self._refusals())),
                KeyValue(key='plant_restarts', value=str(self._restarts.restarts)),
                KeyValue(key='str_restarts', value=str(self._str_restarts)),
                KeyValue(key='failed_writes', value=str(self._failed_writes())),
            ],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    def _event(self, action: int, detail: str, *, mode: int = 0, sample: int | None = None) -> None:
        index = self._sample_index if sample is None else max(0, sample)
        event = SupervisorEvent(sample_index=index, action=action, mode=mode, detail=detail)
        event.header.stamp = self.get_clock().now().to_msg()
        self._event_pub.publish(event)
        self.get_logger().info(f'event at sample {self._sample_index}: {detail}')


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run flutter_supervisor supervisor``."""
    # Its own Fast DDS profile: it announces itself often, so newcomers are seen at once.
    return run_node(SupervisorNode, args, profile=WATCH_PROFILE)


if __name__ == '__main__':
    raise SystemExit(main())
