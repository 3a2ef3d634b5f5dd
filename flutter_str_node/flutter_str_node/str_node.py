"""STR node: one self-tuning-regulator step per sensor sample.

Subscribes to the modal sensor, calls ``flutter_core.SelfTuningRegulator.step`` and publishes
the aileron command and the STR state. All mathematics lives in flutter_core; this node holds
parameters, QoS and messages.

Every sensor sample that is not stale (a duplicate, a late sample or a replay, at most
``DEFAULT_STALE_WINDOW`` below the last one) is answered with a finite command within the
actuator limit: an implausible ``y`` is gated by the core and answered from its prediction.
The health of the estimator (gated samples, fallback) is published in ``StrState``, on
``AileronCommand.fallback`` and on ``/diagnostics``.

Sequence integrity (``flutter_core.sample_sequence``, ``docs/reliability.md``): the RLS never
takes non-adjacent samples for adjacent ones.

* A forward gap in ``ModalSensorSample.sequence`` (samples lost) and a plant restart (the
  sequence back to 0, or far below the last one) are passed to the core as a discontinuity:
  the regressor history restarts (held over a gap, at rest after a restart), theta and P are
  kept, and the next three steps make no update. A restart is taken up at once; pending mode
  switches and releases, which named samples of the old plant, are dropped.
* What the plant applied: ``AileronCommand.applied`` is what we ask for. When the plant misses
  a deadline it holds its previous command (or zeroes it) instead, and says so in
  ``PlantStatus``, which it publishes on every miss: ``holding_command`` true and
  ``applied_command`` the value in force over the step into ``sample_index``, i.e. in place
  of our answer to ``sample_index - 1``. The node puts that value into the core's history
  (``SelfTuningRegulator.correct_applied``) while it is still in the regressor (the last three
  commands), or after the step on that sample if the status came first. The status travels
  on its own topic, so the updates the core made before it arrived keep our value: one per
  sample the status came late (it follows the sample it names, so usually one).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from flutter_core import ConfigurationError, ControllerMode, SelfTuningRegulator
from flutter_core.sample_sequence import SampleSequence, SequenceEvent, apply_sequence_verdict
from flutter_core.selftuner import str_state_fields
from flutter_core.str_parameters import (
    CONFIG_PARAMETERS,
    P0_NAMES,
    config_from_parameters,
    default_parameters,
    parse_mode,
)
from flutter_msgs.msg import (
    AileronCommand,
    ModalSensorSample,
    PlantStatus,
    StoresReleaseEvent,
    StrState,
)
from flutter_msgs.srv import SetControllerMode
from flutter_node_common.authentication import KeystoreError, Refusal
from flutter_node_common.graph import (
    AILERON_COMMAND,
    DIAGNOSTICS_TOPIC,
    MODAL_SENSOR,
    PLANT_STATUS,
    SET_CONTROLLER_MODE_SERVICE,
    STORES_RELEASE,
    STR_STATE,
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

if TYPE_CHECKING:
    from flutter_core.selftuner import StrStep

__all__ = ['StrNode', 'main']

_MODE_TO_MSG = {
    ControllerMode.OPEN_LOOP: AileronCommand.MODE_OPEN_LOOP,
    ControllerMode.FIXED_GAIN: AileronCommand.MODE_FIXED_GAIN,
    ControllerMode.ADAPTIVE: AileronCommand.MODE_ADAPTIVE,
}
_MSG_TO_MODE = {value: mode for mode, value in _MODE_TO_MSG.items()}
#: Refused control messages logged one by one; diagnostics count the rest.
_LOGGED_REFUSALS = 20
#: Wall time between two summary lines of dropped or gated samples [s]: a flood of bad
#: samples costs one line per interval, not one per sample.
LOG_SUMMARY_PERIOD_S = 1.0
#: Commands the core keeps in its regressor (u_{t-1}, u_{t-2}, u_{t-3}): a held command
#: reported for an older one has left it.
_REGRESSOR_COMMANDS = 3
#: Holds reported for commands of samples not yet stepped on (the STR lagging), kept until
#: their sample comes: a few samples' worth, not more.
_PENDING_HOLDS = 8
#: Held commands logged one by one; diagnostics count the rest.
_LOGGED_HOLDS = 5


#: description, range enforced by rclpy, and further constraints, per parameter.
_PARAMETER_DOCS = {
    'mode': ('Controller mode at start-up', None, 'open_loop, fixed_gain or adaptive'),
    'lambda_prime': (
        "Control weighting lambda' of the GMV cost (2.6) [g/rad]",
        float_range(0.0, 10.0),
        '',
    ),
    'beta': ('Nominal RLS forgetting factor beta [-]', float_range(0.5, 1.0), ''),
    'b0_bar': ('Fixed leading control coefficient b0_bar [g/rad]; 0 = design b0', None, ''),
    'theta0': ('Initial estimate [f0, f1, g1/g0, g2/g0]; [0.0] = from the design', None, ''),
    'p0_choice': ('Initial RLS covariance', None, ', '.join(P0_NAMES)),
    'trace_limit': (
        'Wind-up safeguard: bound on trace(P); 0 disables it (the raw algorithm)',
        float_range(0.0, 1e12),
        '',
    ),
    'actuator_limit': ('Aileron limit [rad]', float_range(1e-4, 1.0), ''),
    'release_beta_min': (
        'Smallest beta of the stores-release schedule (beta_p = 1 - 1/(p+1)) [-]',
        float_range(0.01, 1.0),
        '',
    ),
    'design_a1': ('Design model a1 [-]', None, ''),
    'design_a2': ('Design model a2 [-]', None, ''),
    'design_b0': ('Design model b0 [g/rad]', None, 'non-zero'),
    'design_b1': ('Design model b1 [g/rad]', None, ''),
    'sample_rate': (
        'Sample rate of the loop [Hz]; with the default design_* values the design model is '
        'the published plant discretised at this rate (read-only)',
        float_range(1.0, 5000.0),
        '',
    ),
    'y_limit': ('Plausibility gate: physical range |y| <= y_limit [g]; 0 = off', None, '>= 0'),
    'rate_limit': ('Plausibility gate: rate bound [g/s]; 0 = off', None, '>= 0'),
    'huber_k': (
        'Huber threshold of the robust RLS weight [error scales]; 0 = plain RLS',
        float_range(0.0, 100.0),
        '',
    ),
    'reject_k': (
        'Gross-error threshold: weight 0, sample kept out of the estimator [error scales]; 0 = off',
        float_range(0.0, 1e6),
        '',
    ),
    'scale_window': ('Samples of the median error scale', int_range(3, 10000), ''),
    'health_monitor': ('Health monitor with fallback to the last known-good theta', None, ''),
    'health_theta_limit': ('Largest plausible |theta_i| [-]', float_range(1e-6, 1e12), ''),
    'health_error_limit': ('Largest plausible prediction error [g]', float_range(1e-9, 1e12), ''),
    'health_pole_limit': (
        'Largest plausible implied closed-loop pole radius [-]',
        float_range(1e-6, 1e12),
        '',
    ),
    'health_good_dwell': ('Healthy steps that confirm a known-good theta', int_range(1, 10**7), ''),
    'health_recovery_samples': (
        'Healthy shadow steps in a row before adaptation re-enters after a fallback',
        int_range(1, 10**7),
        '',
    ),
}
_READ_ONLY = frozenset({'sample_rate'})


class StrNode(LoggedParameterChanges, Node):
    """Adapter between DDS and the plain-Python self-tuning regulator."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('str', **kwargs)  # type: ignore[arg-type]
        self._declare_parameters()
        values = {name: self.get_parameter(name).value for name in CONFIG_PARAMETERS}
        config = config_from_parameters(values)  # a bad start-up value fails loudly here
        mode = parse_mode(self.get_parameter('mode').value)
        self._str = SelfTuningRegulator(config, mode=mode)
        self._last_sequence = -1
        self._sequence = SampleSequence()
        self._rejected = 0
        self._held_commands = 0  # plant holds put into the regressor
        self._pending_holds: dict[int, float] = {}  # sample answered -> what the plant held
        self._unlogged_lost = 0
        self._refused_messages = 0  # control messages and parameter changes refused
        self._unlogged_rejected = 0
        self._unlogged_gated = 0
        self._next_summary = 0.0  # monotonic time of the next summary line
        self._last_health: tuple[bool, int] = (False, 0)  # fallback, fallbacks
        self._last_step: StrStep | None = None
        self._seen_releases: set[int] = set()
        self._samples_since_release = -1
        # Mode switches and releases wait for the sample they name (lockstep determinism).
        self._pending_mode: tuple[int, ControllerMode] | None = None
        self._pending_release: int | None = None
        self._late_events = 0
        try:  # the keystore of a secured run: a bad one stops the STR before it serves
            self._auth = ControlAuth(
                'str',
                declare_keystore(self),
                (STORES_RELEASE.name, SET_CONTROLLER_MODE_SERVICE),
                counter_floor=declare_counter_floor(self),
            )
        except KeystoreError as error:
            self.get_logger().fatal(f'STR cannot start: {error}')
            raise
        self._syncing_mode = False  # our own write of `mode` after a (checked) service switch

        # A failed write is counted and logged, and the next sample is served (publishing.py).
        self._command_pub = GuardedPublisher(
            self.create_publisher(AileronCommand, AILERON_COMMAND.name, qos_for(AILERON_COMMAND)),
            self.get_logger(),
        )
        self._state_pub = GuardedPublisher(
            self.create_publisher(StrState, STR_STATE.name, qos_for(STR_STATE)),
            self.get_logger(),
        )
        # The sensor is taken only once the commands and the state reach every reader.
        self._reader_gate = ReaderGate(
            self,
            {AILERON_COMMAND.name: self._command_pub, STR_STATE.name: self._state_pub},
            declare_expected_readers(self),
            self._subscribe_to_sensor,
            named=declare_expected_reader_nodes(self),
        )
        self.create_subscription(
            StoresReleaseEvent,
            STORES_RELEASE.name,
            self._on_stores_release,
            qos_for(STORES_RELEASE),
        )
        # What the plant applied after a deadline miss (its hold) reaches the regressor.
        self.create_subscription(
            PlantStatus, PLANT_STATUS.name, self._on_plant_status, qos_for(PLANT_STATUS)
        )
        self._diagnostics_pub = GuardedPublisher(
            self.create_publisher(
                DiagnosticArray, DIAGNOSTICS_TOPIC.name, qos_for(DIAGNOSTICS_TOPIC)
            ),
            self.get_logger(),
        )
        self.create_service(SetControllerMode, SET_CONTROLLER_MODE_SERVICE, self._on_set_mode)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.create_timer(1.0, self._publish_diagnostics)  # node clock: sim time in lockstep
        self.get_logger().info(
            f'STR: mode {mode.name}, lambda_prime {config.lambda_prime:g}, beta {config.beta:g},'
            f' P0 {config.p0_choice.name}, trace limit {config.trace_limit}'
        )

    def _subscribe_to_sensor(self) -> None:
        self.create_subscription(
            ModalSensorSample, MODAL_SENSOR.name, self._on_sample, qos_for(MODAL_SENSOR)
        )

    def close(self) -> None:
        """Wait until the readers have the last commands and states (rclpy still runs)."""
        wait_for_acknowledgements((self._command_pub, self._state_pub), self.get_logger())

    # -- parameters -------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        """Declare every tuning value with its default (flutter_core), unit and range."""
        defaults = default_parameters()
        for name, (description, value_range, constraints) in _PARAMETER_DOCS.items():
            declare(
                self,
                name,
                defaults[name],
                description,
                value_range=value_range,
                constraints=constraints,
                read_only=name in _READ_ONLY,
            )

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Accept a change only if it gives a valid configuration (applied after the set)."""
        if self._auth.secured and not self._syncing_mode:
            # The parameter services cannot carry a tag: anyone on the domain could call them
            # and switch the mode or retune the law. A secured run takes no run-time change.
            self._refused_messages += 1
            return SetParametersResult(
                successful=False,
                reason='secured run: parameters cannot be changed at run time (the parameter '
                'services are not authenticated; run unsecured to tune)',
            )
        try:
            self._config_after(parameters)
        except (ConfigurationError, ValueError, TypeError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        """Post-set: the values are now the node's; rebuild the regulator's configuration."""
        mode, config = self._config_after(parameters)
        if config is not None:
            self._str.reconfigure(config)
        if mode is not None and mode is not self._str.mode:
            self._set_mode(mode, self._last_sequence, sync_parameter=False)

    def _config_after(
        self, parameters: list[Parameter]
    ) -> tuple[ControllerMode | None, object | None]:
        """The mode and configuration these changes would give (raises if invalid)."""
        changes = {p.name: p.value for p in parameters}
        mode = parse_mode(changes['mode']) if 'mode' in changes else None
        config = None
        if set(changes) & set(CONFIG_PARAMETERS):
            values = {name: self.get_parameter(name).value for name in CONFIG_PARAMETERS}
            values.update({k: v for k, v in changes.items() if k in CONFIG_PARAMETERS})
            for name in ('y_limit', 'rate_limit'):
                if float(values[name]) < 0.0:
                    raise ValueError(f'{name} must be >= 0 (0 = off), got {values[name]}')
            config = config_from_parameters(values)
        return mode, config

    # -- the loop ---------------------------------------------------------------------------
    def _on_sample(self, msg: ModalSensorSample) -> None:
        verdict = self._sequence.observe(msg.sequence)
        if not verdict.accepted:
            # Duplicates and replays: counted, summarised, and cheap (a flood must not delay
            # the real samples queued behind it).
            self._rejected += 1
            self._unlogged_rejected += 1
            self._maybe_log_summary()
            return
        if verdict.event is SequenceEvent.RESTART:
            self._on_plant_restart(msg.sequence)
        elif verdict.event is SequenceEvent.GAP:
            self._unlogged_lost += verdict.lost
            self._maybe_log_summary()
        apply_sequence_verdict(self._str, verdict)  # gap, restart: no mixed regressor
        self._apply_due_events(msg.sequence)
        step = self._str.step(msg.y)  # never raises: bad y is gated and answered
        self._last_sequence = msg.sequence
        held = self._pending_holds.pop(msg.sequence, None)
        if held is not None:  # the plant reported the hold before we answered
            self._put_hold(msg.sequence, 0, held)
        for stale in [k for k in self._pending_holds if k < msg.sequence]:
            del self._pending_holds[stale]  # their samples were lost
        self._last_step = step
        command = AileronCommand(
            sample_stamp=msg.header.stamp,
            sample_sequence=msg.sequence,
            commanded=float(step.u_commanded),
            applied=float(step.u_applied),
            saturated=bool(step.saturated),
            mode=_MODE_TO_MSG[step.mode],
            fallback=bool(step.fallback),
        )
        # Never stamped before the sample it answers: under sim time the node's clock can still
        # read the previous sample (the plant publishes /clock just after the sample).
        now = self.get_clock().now().to_msg()
        sample = msg.header.stamp
        later = (now.sec, now.nanosec) >= (sample.sec, sample.nanosec)
        command.header.stamp = now if later else sample
        command.header.frame_id = 'aileron'
        self._command_pub.publish(self._auth.sign(AILERON_COMMAND.name, command))
        state = StrState(
            sample_index=msg.sequence,
            samples_since_release=self._samples_since_release,
            rejected_samples=self._rejected,
            late_events=self._late_events,
            **str_state_fields(step),
        )
        state.header = command.header
        self._state_pub.publish(state)
        if step.gated:
            self._unlogged_gated += 1
            self._maybe_log_summary()
        if (step.fallback, step.fallbacks) != self._last_health:
            self._on_health_change(step)

    def _maybe_log_summary(self) -> None:
        """One line per LOG_SUMMARY_PERIOD_S with what was dropped and gated since the last."""
        now = time.monotonic()
        if now < self._next_summary:
            return
        self._next_summary = now + LOG_SUMMARY_PERIOD_S
        parts = []
        if self._unlogged_lost:
            parts.append(
                f'{self._unlogged_lost} sensor samples lost in gaps, no update across them '
                f'({self._sequence.lost} in {self._sequence.count(SequenceEvent.GAP)} gaps '
                'in all)'
            )
        if self._unlogged_rejected:
            parts.append(
                f'{self._unlogged_rejected} duplicate or out-of-order sensor samples dropped '
                f'(last sequence {self._last_sequence}; {self._rejected} in all)'
            )
        if self._unlogged_gated:
            gated = self._last_step.gated_samples if self._last_step else 0
            parts.append(
                f'{self._unlogged_gated} implausible sensor samples gated and answered from '
                f'the prediction ({gated} in all)'
            )
        self._unlogged_rejected = self._unlogged_gated = self._unlogged_lost = 0
        if parts:
            self.get_logger().warning('; '.join(parts))

    def _on_health_change(self, step: StrStep) -> None:
        self._last_health = (step.fallback, step.fallbacks)
        if step.fallback:
            self.get_logger().error(
                f'health monitor: {step.health_reason.name.lower()} at sample '
                f'{self._last_sequence}; the law is on the last known-good theta '
                f'{tuple(round(v, 4) for v in step.theta)} (fallback {step.fallbacks})'
            )
        else:
            self.get_logger().info(
                f'health monitor: estimate healthy again, adaptation re-entered at sample '
                f'{self._last_sequence}'
            )
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        step = self._last_step
        gated = step.gated_samples if step else 0
        if step is not None and step.fallback:
            level, message = (
                DiagnosticStatus.ERROR,
                (f'fallback: {step.health_reason.name.lower()}; law on the last known-good theta'),
            )
        elif self._unlogged_gated or (step is not None and step.gated):
            level, message = DiagnosticStatus.WARN, 'implausible sensor samples gated'
        elif self._refused_messages:
            level = DiagnosticStatus.ERROR
            message = f'refused control messages: {self._auth.describe_refused()}'
        else:
            level, message = DiagnosticStatus.OK, 'estimator healthy'
        status = DiagnosticStatus(
            level=level,
            name='flutter_str: estimator',
            hardware_id='flutter',
            message=message,
            values=[
                KeyValue(key='fallback', value=str(bool(step and step.fallback))),
                KeyValue(key='fallbacks', value=str(step.fallbacks if step else 0)),
                KeyValue(
                    key='health_reason',
                    value=step.health_reason.name.lower() if step else 'none',
                ),
                KeyValue(key='gated_samples', value=str(gated)),
                KeyValue(key='rejected_samples', value=str(self._rejected)),
                KeyValue(key='lost_samples', value=str(self._sequence.lost)),
                KeyValue(key='sequence_gaps', value=str(self._sequence.count(SequenceEvent.GAP))),
                KeyValue(
                    key='plant_restarts',
                    value=str(self._sequence.count(SequenceEvent.RESTART)),
                ),
                KeyValue(key='held_commands', value=str(self._held_commands)),
                KeyValue(key='sample_index', value=str(self._last_sequence)),
                KeyValue(key='secured', value=str(self._auth.secured)),
                KeyValue(key='refused_messages', value=str(self._refused_messages)),
            ],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    # -- sequence integrity -----------------------------------------------------------------
    def _on_plant_restart(self, sequence: int) -> None:
        """The plant counts again from ``sequence``: forget what named the old plant's samples."""
        dropped = [
            f'mode switch at {self._pending_mode[0]}' if self._pending_mode else '',
            f'stores release at {self._pending_release}' if self._pending_release else '',
        ]
        self._pending_mode = self._pending_release = None
        self._pending_holds.clear()
        self._seen_releases.clear()  # the new plant's samples may name the same indices
        dropped_text = ', '.join(d for d in dropped if d)
        self.get_logger().warning(
            f'plant restart: sample {sequence} after {self._last_sequence}; regressor history '
            'restarted at rest, estimate kept, no update for 3 samples'
            + (f'; pending {dropped_text} dropped' if dropped_text else '')
        )

    def _on_plant_status(self, msg: PlantStatus) -> None:
        if not msg.holding_command:
            return  # our commands are in force
        # The plant's value replaced our answer to the sample before the one it produced.
        answered = int(msg.sample_index) - 1
        age = self._last_sequence - answered
        if self._last_sequence < 0 or answered < 0:
            return
        if 0 <= age < _REGRESSOR_COMMANDS:
            self._put_hold(answered, age, float(msg.applied_command))
        elif -_PENDING_HOLDS <= age < 0 and len(self._pending_holds) < _PENDING_HOLDS:
            self._pending_holds[answered] = float(msg.applied_command)
        # Older (or another plant's): the command has left the regressor.

    def _put_hold(self, answered: int, age: int, applied: float) -> None:
        if not self._str.correct_applied(age, applied):
            return
        self._held_commands += 1
        if self._held_commands <= _LOGGED_HOLDS:  # then diagnostics count the rest
            self.get_logger().warning(
                f'plant held u = {applied:+.4f} in place of our answer to sample {answered}: '
                f'the regressor holds it ({self._held_commands} so far)'
            )

    def _apply_due_events(self, sequence: int) -> None:
        """Apply a pending mode switch or stores release that is due at this sample."""
        if self._samples_since_release >= 0:
            self._samples_since_release += 1
        if self._pending_mode is not None and sequence >= self._pending_mode[0]:
            self._set_mode(self._pending_mode[1], sequence)
            self._pending_mode = None
        if self._pending_release is not None and sequence >= self._pending_release:
            self._start_release(sequence)
            self._pending_release = None

    def _set_mode(
        self, mode: ControllerMode, sequence: int, *, sync_parameter: bool = True
    ) -> None:
        self._str.set_mode(mode)
        self.get_logger().info(f'controller mode -> {mode.name} at sample {sequence}')
        if sync_parameter:
            # A switch by service must leave the `mode` parameter telling the truth.
            self._syncing_mode = True
            try:
                self.set_parameters([Parameter('mode', value=mode.name.lower())])
            finally:
                self._syncing_mode = False

    def _start_release(self, sequence: int) -> None:
        self._str.start_stores_release()
        self._samples_since_release = 0
        self.get_logger().info(f'stores released: beta schedule started at sample {sequence}')

    def _refused(self, channel: str, refusal: Refusal, sender: str) -> None:
        self._refused_messages += 1
        if self._refused_messages <= _LOGGED_REFUSALS:  # then diagnostics count the rest
            self.get_logger().error(
                f'refused {channel} ({refusal.value}, sender {sender or "(none)"!r}); '
                f'{self._refused_messages} refused so far'
            )

    def _on_stores_release(self, msg: StoresReleaseEvent) -> None:
        refusal = self._auth.check(STORES_RELEASE.name, msg)
        if refusal is not None:
            self._refused(STORES_RELEASE.name, refusal, msg.auth.sender)
            return
        if msg.sample_index in self._seen_releases:
            return  # the same latched event seen again
        self._seen_releases.add(msg.sample_index)
        if msg.sample_index <= self._last_sequence:
            self._late_events += 1
            self.get_logger().warning(
                f'stores release for sample {msg.sample_index} arrived at '
                f'sample {self._last_sequence}: applied late'
            )
            self._start_release(self._last_sequence)
        else:
            self._pending_release = msg.sample_index

    def _on_set_mode(
        self, request: SetControllerMode.Request, response: SetControllerMode.Response
    ) -> SetControllerMode.Response:
        response.previous_mode = _MODE_TO_MSG[self._str.mode]
        refusal = self._auth.check(SET_CONTROLLER_MODE_SERVICE, request)
        if refusal is not None:
            self._refused(SET_CONTROLLER_MODE_SERVICE, refusal, request.auth.sender)
            response.success = False
            response.message = f'refused: {refusal.value}'
            return response
        mode = _MSG_TO_MODE.get(request.mode)
        if mode is None:
            response.success = False
            response.message = f'unknown mode {request.mode}; expected 0, 1 or 2'
            return response
        response.success = True
        if request.effective_sample == 0:
            self._set_mode(mode, self._last_sequence)
            response.message = f'mode {mode.name} from now'
        elif request.effective_sample <= self._last_sequence:
            self._late_events += 1
            response.late = True
            self._set_mode(mode, self._last_sequence)
            response.message = (
                f'mode {mode.name}: sample {request.effective_sample} already '
                f'passed, applied at {self._last_sequence}'
            )
            self.get_logger().warning(response.message)
        else:
            self._pending_mode = (request.effective_sample, mode)
            response.message = f'mode {mode.name} from sample {request.effective_sample}'
        return response


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run flutter_str_node str``."""
    return run_node(StrNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
