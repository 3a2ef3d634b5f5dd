"""Fuzz target: the subscription and service handlers of the STR, plant and supervisor nodes.

Each node is built in-process on a private rclpy ``Context`` (its own leased ROS domain), with
no executor spinning. The harness calls its handlers directly (``_on_sample``,
``_on_command``, ``_on_plant_status``, ...) with messages built from fuzzed field values, and
replaces the publisher inside each of the node's ``GuardedPublisher`` with a recorder that
serialises every message (what ``publish`` would do) and keeps it for the checks. Every
input goes through a CDR round trip first, so the handler gets what a subscription would.

Inputs (hypothesis strategies, ``builds()`` over the message classes):

* floats: NaN (both signs), +/-inf, subnormals, the largest doubles, values at and just beyond
  the limits, and any double;
* sample indices relative to the node's current one (next, forward gaps, duplicates, a few
  back, a restart to 0) or absolute (0, 2^63 - 1, 2^63, 2^64 - 1, any uint64);
* stamps anywhere in the int32/uint32 range (past, future, unnormalised nanoseconds);
* strings of any content (NUL, format specifiers, non-ASCII) and length (up to 100 000);
* arrays: the message types here have fixed-length arrays only, whose setters refuse a wrong
  length, so no wrong-length array can reach a handler;
* runs of sensor samples or commands (a hypothesis-drawn seed, length and shares of irregular
  sequences and bad values, expanded by a seeded generator) for volume. The STR's sensor runs
  are closed through a reduced-order plant core driven by the STR's applied command, so the
  clean samples are plausible flutter signals.

Secured (``--secured``): the node gets a test keystore (``write_keystore``) and the harness
signs its control messages with the right identity, so the handlers behind the MAC check are
reached; a share of them is sent unsigned, signed by the wrong identity, tampered with after
signing, or replayed, which must be refused.

Properties, checked after every handler call:

* no handler raises (any exception is a violation);
* every message the node publishes serialises;
* STR: every AileronCommand has a finite ``applied`` within the STR's ``actuator_limit``; each
  sensor sample is answered by at most one command, for that sample, and one not answered is
  counted as rejected; the published theta is finite;
* plant: the command applied to the plant core and ``PlantStatus.applied_command`` are finite
  and within the plant's ``actuator_limit``; the sensor samples it publishes count up by one;
* supervisor: its status, events and diagnostics serialise (``_publish_diagnostics`` is
  called after every input).

``python fuzz/fuzz_nodes.py --node str --runs N --seed S [--secured]``: at least ``N`` handler
calls on fresh nodes (hypothesis examples in batches until the count is reached).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import random
import struct
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy
from builtin_interfaces.msg import Time
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis import strategies as st
from rclpy.context import Context
from rclpy.logging import LoggingSeverity
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Header

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _fuzzlib import PropertyViolation

from flutter_bringup.domains import DEFAULT_DOMAINS, acquire_domain
from flutter_core.flight import FlightCondition as CoreCondition
from flutter_core.flight import StoresConfiguration
from flutter_core.plant import ReducedOrderPlant
from flutter_msgs.msg import (
    AileronCommand,
    Authentication,
    FlightCondition,
    ModalSensorSample,
    PlantStatus,
    StoresReleaseEvent,
    SupervisorStatus,
)
from flutter_msgs.srv import ReleaseStores, SetControllerMode
from flutter_node_common.authentication import write_keystore
from flutter_node_common.graph import (
    AILERON_COMMAND,
    RELEASE_STORES_SERVICE,
    SET_CONTROLLER_MODE_SERVICE,
    STORES_RELEASE,
    SUPERVISOR_STATUS,
)
from flutter_node_common.message_auth import ControlAuth
from flutter_node_common.publishing import GuardedPublisher

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from rclpy.node import Node

UINT64_MAX = 2**64 - 1
SUBNORMAL = 5e-324
SPECIAL_FLOATS = (
    math.nan,
    -math.nan,
    math.inf,
    -math.inf,
    SUBNORMAL,
    -SUBNORMAL,
    2.2250738585072014e-308,
    1.7976931348623157e308,
    -1.7976931348623157e308,
    1e30,
    -1e30,
    1e6,
    10.000001,
    -10.0,
    0.1,
    -0.1,
    0.10000000000000002,
    0.0,
    -0.0,
)
SPECIAL_INDICES = (0, 1, 2**31 - 1, 2**32, 2**53 + 1, 2**63 - 1, 2**63, UINT64_MAX - 1, UINT64_MAX)
LONG_TEXT = 'x' * 100_000
SPECIAL_TEXT = ('', '\x00', '%s%n{}{0}', '\u00e9\u4e2d\U0001f680', '\n\r\t', LONG_TEXT)
#: The identities that may send on each channel a node receives (authentication.py).
SIGNER_OF = {
    AILERON_COMMAND.name: 'str',
    STORES_RELEASE.name: 'supervisor',
    SUPERVISOR_STATUS.name: 'supervisor',
    SET_CONTROLLER_MODE_SERVICE: 'supervisor',
    RELEASE_STORES_SERVICE: 'operator',
}

#: No parameter services and no /rosout writer: nobody calls or reads them here, and their
#: endpoints were most of a node's start-up time.
NODE_OPTIONS = {'start_parameter_services': False, 'enable_rosout': False}

# -- strategies -------------------------------------------------------------------------------
any_float = st.one_of(
    st.sampled_from(SPECIAL_FLOATS),
    st.floats(),
    st.floats(-1.0, 1.0),
    st.builds(lambda b: struct.unpack('<d', b)[0], st.binary(min_size=8, max_size=8)),
)
small_float = st.one_of(st.floats(-0.2, 0.2), any_float)
text = st.one_of(st.sampled_from(SPECIAL_TEXT), st.text(max_size=40))
uint8 = st.integers(0, 255)
uint64 = st.one_of(st.sampled_from(SPECIAL_INDICES), st.integers(0, UINT64_MAX))
int64 = st.one_of(st.sampled_from((-1, 0, -(2**63), 2**63 - 1)), st.integers(-(2**63), 2**63 - 1))
stamps = st.builds(
    Time,
    sec=st.one_of(st.sampled_from((0, -1, -(2**31), 2**31 - 1)), st.integers(-(2**31), 2**31 - 1)),
    nanosec=st.one_of(
        st.sampled_from((0, 999_999_999, 10**9, 2**32 - 1)), st.integers(0, 2**32 - 1)
    ),
)
headers = st.builds(Header, stamp=stamps, frame_id=text)
auths = st.builds(
    Authentication,
    sender=st.one_of(st.sampled_from(('', 'str', 'plant', 'supervisor', 'operator')), text),
    counter=uint64,
    tag=st.lists(uint8, min_size=16, max_size=16),
)
#: A sample index relative to the node's current one (mostly near it), or an absolute one.
index_ops = st.one_of(
    st.tuples(st.just('rel'), st.integers(-4, 4)),
    st.tuples(st.just('rel'), st.integers(-300, 300)),
    st.tuples(st.just('abs'), uint64),
)
#: How a control message is authenticated in a secured run (ignored unsecured).
auth_modes = st.sampled_from(
    ('signed',) * 6 + ('unsigned', 'wrong_identity', 'tampered', 'replayed')
)


def resolve(op: tuple[str, int], current: int) -> int:
    """The uint64 index an index op names, relative to ``current``."""
    kind, value = op
    index = value if kind == 'abs' else current + value
    return min(max(index, 0), UINT64_MAX)


@dataclass(frozen=True)
class Event:
    """One input: a handler to call with a message (or none), and how to fill it in."""

    kind: str
    msg: Any = None
    index: tuple[str, int] = ('rel', 0)
    auth: str = 'signed'


@dataclass(frozen=True)
class Run:
    """A run of ``length`` inputs expanded by ``random.Random(seed)``."""

    kind: str
    length: int
    seed: int
    irregular: float  # share of inputs with an irregular index
    bad: float  # share of bad values


def runs(kind: str, max_length: int) -> st.SearchStrategy[Run]:
    shares = st.one_of(st.just(0.0), st.floats(0.0, 1.0), st.sampled_from((0.01, 0.05, 1.0)))
    return st.builds(
        Run,
        kind=st.just(kind),
        length=st.integers(1, max_length),
        seed=st.integers(0, 2**32 - 1),
        irregular=shares,
        bad=shares,
    )


def event(kind: str, msg: st.SearchStrategy[Any], *, auth: bool = False) -> st.SearchStrategy:
    return st.builds(
        Event,
        kind=st.just(kind),
        msg=msg,
        index=index_ops,
        auth=auth_modes if auth else st.just('signed'),
    )


sensor_msgs = st.builds(ModalSensorSample, header=headers, y=any_float)
command_msgs = st.builds(
    AileronCommand,
    header=headers,
    sample_stamp=stamps,
    commanded=any_float,
    applied=small_float,
    saturated=st.booleans(),
    mode=uint8,
    fallback=st.booleans(),
    auth=auths,
)
plant_status_msgs = st.builds(
    PlantStatus,
    header=headers,
    deadline_misses=uint64,
    late_commands=uint64,
    holding_command=st.booleans(),
    loss_action=text,
    applied_command=small_float,
    structural_limit=any_float,
    diverged=st.booleans(),
    divergence_sample=int64,
    divergence_time=any_float,
    refused_commands=uint64,
    clamped_commands=uint64,
    refused_messages=uint64,
)
release_msgs = st.builds(StoresReleaseEvent, header=headers, source=uint8, reason=text, auth=auths)
supervisor_status_msgs = st.builds(
    SupervisorStatus,
    header=headers,
    health=uint8,
    rms_y=any_float,
    saturation_fraction=any_float,
    controller_lost=st.booleans(),
    stores_released=st.booleans(),
    mode_switch_sample=int64,
    auth=auths,
)
condition_msgs = st.builds(
    FlightCondition,
    header=headers,
    speed_ratio=st.one_of(st.floats(0.0, 3.0), any_float),
    stores=uint8,
    plant_model=text,
    a=st.lists(any_float, min_size=2, max_size=2),
    b=st.lists(any_float, min_size=2, max_size=2),
    c=st.lists(any_float, min_size=2, max_size=2),
    dt=st.one_of(st.sampled_from((0.01, 0.001, 1.0, 2e-4)), any_float),
    gust_intensity=any_float,
    sensor_noise_intensity=any_float,
)
mode_requests = st.builds(SetControllerMode.Request, mode=uint8, auth=auths)
release_requests = st.builds(ReleaseStores.Request, reason=text, auth=auths)
mode_responses = st.one_of(
    st.none(),
    st.builds(
        SetControllerMode.Response,
        success=st.booleans(),
        message=text,
        late=st.booleans(),
        previous_mode=uint8,
    ),
)

STR_EVENTS = st.lists(
    st.one_of(
        runs('sensor_run', 400),
        runs('sensor_run', 400),
        event('sensor', sensor_msgs),
        event('plant_status', plant_status_msgs),
        event('release', release_msgs, auth=True),
        event('set_mode', mode_requests, auth=True),
        st.just(Event('diagnostics')),
    ),
    max_size=40,
)
PLANT_EVENTS = st.lists(
    st.one_of(
        runs('command_run', 300),
        runs('command_run', 300),
        event('command', command_msgs, auth=True),
        event('supervisor_status', supervisor_status_msgs, auth=True),
        event('release', release_msgs, auth=True),
        st.just(Event('tick')),
        st.just(Event('watchdog')),
    ),
    max_size=40,
)
SUPERVISOR_EVENTS = st.lists(
    st.one_of(
        runs('sensor_run', 300),
        event('sensor', sensor_msgs),
        event('command', command_msgs, auth=True),
        event('condition', condition_msgs),
        event('plant_status', plant_status_msgs),
        event('release_request', release_requests, auth=True),
        st.builds(Event, kind=st.just('mode_answer'), msg=mode_responses),
        st.just(Event('watch_graph')),
    ),
    max_size=40,
)


def bad_value(rng: random.Random) -> float:
    """A named bad value or any bit pattern."""
    if rng.random() < 0.7:
        return rng.choice(SPECIAL_FLOATS)
    return struct.unpack('<d', rng.randbytes(8))[0]


def irregular_index(rng: random.Random, last: int) -> int:
    """A duplicate, a step back, a restart, a forward gap or an extreme index."""
    choice = rng.randrange(9)
    value = (
        last,
        last - rng.randint(1, 5),
        last - rng.randint(1, 150),
        0,
        last + rng.randint(2, 5),
        last + rng.randint(2, 10**6),
        UINT64_MAX,
        2**63,
        rng.randrange(UINT64_MAX + 1),
    )[choice]
    return min(max(value, 0), UINT64_MAX)


def next_index(rng: random.Random, run: Run, last: int) -> int:
    if rng.random() < run.irregular:
        return irregular_index(rng, last)
    return last + 1 if last < UINT64_MAX else 0


# -- the bench --------------------------------------------------------------------------------
class Recorder:
    """Stands in for an rclpy publisher: serialises each message and keeps it."""

    def __init__(self, topic_name: str) -> None:
        self.topic_name = topic_name
        self.sent: list[Any] = []
        self.total = 0

    def publish(self, msg: Any) -> None:
        serialize_message(msg)  # raises for a field the message cannot carry
        self.sent.append(msg)
        self.total += 1

    def wait_for_all_acked(self, _timeout: object) -> bool:
        return True

    def get_subscription_count(self) -> int:
        return 1

    def take(self) -> list[Any]:
        sent, self.sent = self.sent, []
        return sent


def round_trip(msg: Any) -> Any:
    """What a subscription would hand the callback: the message through CDR."""
    return deserialize_message(serialize_message(msg), type(msg))


@dataclass
class Tally:
    """What a run did."""

    inputs: int = 0
    examples: int = 0
    nodes: int = 0
    published: int = 0
    refused_auth: int = 0
    answered: int = 0
    rejected: int = 0
    accepted_auth: int = 0  # control messages whose MAC verified (secured)


class Bench:
    """A node under test, its recorders and the harness's signers (secured runs)."""

    node_name = ''

    def __init__(self, context: Context, keystore: Path | None, tally: Tally, **params: Any):
        self.tally = tally
        self.secured = keystore is not None
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        if keystore is not None:
            overrides.append(Parameter('keystore', value=str(keystore)))
        self.node = self.build(context, overrides)
        self.node.get_logger().set_level(LoggingSeverity.FATAL)  # a flood of bad input logs
        self.recorders: dict[str, Recorder] = {}
        for value in vars(self.node).values():
            if isinstance(value, GuardedPublisher):
                recorder = Recorder(value.topic_name.rsplit('/', 1)[-1])
                value._publisher = recorder  # the harness's recorder
                self.recorders[recorder.topic_name] = recorder
        self.start()
        self.signers = {
            identity: ControlAuth(identity, keystore, ())
            for identity in {*SIGNER_OF.values(), 'plant'}
        }
        self._last_signed: dict[str, Any] = {}
        self.rng = random.Random(0)
        tally.nodes += 1

    def build(self, context: Context, overrides: list[Parameter]) -> Node:
        raise NotImplementedError

    def start(self) -> None:
        """After the recorders are in: what the node does before its first input."""

    def close(self) -> None:
        auth = self.node._auth
        self.tally.accepted_auth += sum(v.accepted for v in auth.verifiers.values())
        self.tally.refused_auth += auth.refused_total()
        self.node.destroy_node()

    def sign(self, channel: str, msg: Any, mode: str) -> Any:
        """``msg`` authenticated for ``channel`` as ``mode`` says (secured runs)."""
        if not self.secured:
            return msg
        if mode == 'replayed' and channel in self._last_signed:
            return self._last_signed[channel]
        if mode == 'unsigned':
            msg.auth = Authentication()
            return msg
        identity = SIGNER_OF[channel]
        if mode == 'wrong_identity':
            identity = 'plant'
        self.signers[identity].sign(channel, msg)
        if mode == 'tampered':
            msg.auth.counter = (int(msg.auth.counter) + 1) % (UINT64_MAX + 1)
        else:
            self._last_signed[channel] = msg
        return msg

    def call(self, handler: Callable[..., Any], *args: Any, what: str = '') -> Any:
        """Call a handler; any exception is a violation."""
        try:
            result = handler(*args)
        except Exception as error:
            name = getattr(handler, '__name__', repr(handler))
            raise PropertyViolation(
                f'{self.node_name}.{name}({what or args!r}) raised {error!r}'
            ) from error
        self.tally.inputs += 1
        return result

    def taken(self) -> dict[str, list[Any]]:
        sent = {topic: rec.take() for topic, rec in self.recorders.items()}
        self.tally.published += sum(len(v) for v in sent.values())
        return sent

    def play(self, events: list[Event | Run], *, run_scale: float = 1.0) -> None:
        for item in events:
            if isinstance(item, Run):
                self.play_run(replace(item, length=max(1, round(item.length * run_scale))))
            else:
                self.play_event(item)

    def play_run(self, run: Run) -> None:
        raise NotImplementedError

    def play_event(self, event: Event) -> None:
        raise NotImplementedError


def _finite_within(value: float, limit: float) -> bool:
    return math.isfinite(value) and abs(value) <= limit


class StrBench(Bench):
    """The STR node: sensor samples, plant status, stores releases and mode requests."""

    node_name = 'str'

    def build(self, context: Context, overrides: list[Parameter]) -> Node:
        from flutter_str_node.str_node import StrNode  # noqa: PLC0415 - per bench

        node = StrNode(context=context, parameter_overrides=overrides, **NODE_OPTIONS)
        self.limit = float(node.get_parameter('actuator_limit').value)
        self.plant = ReducedOrderPlant(condition=CoreCondition(1.0, StoresConfiguration.CARRIED))
        self.sequence = -1  # the last sequence sent
        return node

    def sample(self, msg: ModalSensorSample) -> None:
        node = self.node
        rejected = node._rejected
        msg = round_trip(msg)
        self.call(node._on_sample, msg, what=f'sequence={msg.sequence}, y={msg.y!r}')
        self.sequence = msg.sequence
        sent = self.taken()
        commands = sent['aileron_command']
        for state in sent['str_state']:
            if not all(math.isfinite(v) for v in state.theta):
                raise PropertyViolation(f'str: theta {list(state.theta)} after y = {msg.y!r}')
        if len(commands) > 1:
            raise PropertyViolation(f'str: {len(commands)} commands for sample {msg.sequence}')
        if not commands:
            if node._rejected != rejected + 1:
                raise PropertyViolation(f'str: sample {msg.sequence} neither answered nor rejected')
            self.tally.rejected += 1
            return
        command = commands[0]
        self.tally.answered += 1
        if command.sample_sequence != msg.sequence:
            raise PropertyViolation(
                f'str: command for {command.sample_sequence} answers sample {msg.sequence}'
            )
        if not _finite_within(command.applied, self.limit):
            raise PropertyViolation(
                f'str: applied {command.applied!r} (limit {self.limit}) after y = {msg.y!r}'
            )
        if math.isfinite(command.applied):
            self.plant.advance(command.applied)
            if not abs(self.plant.output) < 5.0:  # the wing has failed: a new one
                self.plant = ReducedOrderPlant(
                    condition=CoreCondition(1.0, StoresConfiguration.CARRIED),
                    seed=self.rng.randrange(2**31),
                )

    def play_run(self, run: Run) -> None:
        rng = random.Random(run.seed)
        for _ in range(run.length):
            sequence = next_index(rng, run, self.sequence)
            y = bad_value(rng) if rng.random() < run.bad else float(self.plant.output)
            msg = ModalSensorSample(sequence=sequence, y=y)
            msg.header.stamp = Time(sec=sequence // 100 % 2**31, nanosec=sequence % 100 * 10**7)
            self.sample(msg)
            if rng.random() < 0.01:  # a hold reported for the sample just answered
                self.plant_status(PlantStatus(holding_command=True, applied_command=0.05), 1)

    def plant_status(self, msg: PlantStatus, sample_index: int) -> None:
        msg.sample_index = min(max(sample_index, 0), UINT64_MAX)
        self.call(self.node._on_plant_status, round_trip(msg))
        self.check_quiet()

    def check_quiet(self) -> None:
        """A handler that is no sensor sample publishes no command."""
        if self.taken()['aileron_command']:
            raise PropertyViolation('str: a command published outside _on_sample')

    def play_event(self, event: Event) -> None:
        node = self.node
        current = max(self.sequence, 0)
        if event.kind == 'sensor':
            event.msg.sequence = resolve(event.index, self.sequence + 1)
            self.sample(event.msg)
        elif event.kind == 'plant_status':
            self.plant_status(event.msg, resolve(event.index, current + 1))
        elif event.kind == 'release':
            event.msg.sample_index = resolve(event.index, current)
            msg = round_trip(self.sign(STORES_RELEASE.name, event.msg, event.auth))
            self.call(node._on_stores_release, msg)
            self.check_quiet()
        elif event.kind == 'set_mode':
            request = event.msg
            request.effective_sample = resolve(event.index, current)
            request = round_trip(self.sign(SET_CONTROLLER_MODE_SERVICE, request, event.auth))
            response = self.call(
                node._on_set_mode,
                request,
                SetControllerMode.Response(),
            )
            serialize_message(response)
            self.check_quiet()
        elif event.kind == 'diagnostics':
            self.call(node._publish_diagnostics)
            self.check_quiet()


class PlantBench(Bench):
    """The plant node: commands, supervisor status and stores releases; ticks in between."""

    node_name = 'plant'

    def build(self, context: Context, overrides: list[Parameter]) -> Node:
        from flutter_plant_node.plant_node import PlantNode  # noqa: PLC0415 - per bench

        node = PlantNode(context=context, parameter_overrides=overrides, **NODE_OPTIONS)
        self.limit = float(node.get_parameter('actuator_limit').value)
        self.lockstep = bool(node.get_parameter('lockstep').value)
        self.last_sample = -1
        plant = node._plant
        advance = plant.advance

        def checked_advance(u: float) -> float:
            if not _finite_within(u, self.limit):
                raise PropertyViolation(f'plant: applied u = {u!r} (limit {self.limit})')
            return advance(u)

        plant.advance = checked_advance
        return node

    def start(self) -> None:
        self.node._try_start()  # no readers waited for (wait_for_subscribers 0)
        if not self.node._started:
            raise PropertyViolation('plant: did not start without readers')
        self.check()

    def check(self) -> None:
        node = self.node
        latch = node._latch
        if not _finite_within(latch.applied, self.limit):
            raise PropertyViolation(f'plant: latched u = {latch.applied!r}')
        sent = self.taken()
        for msg in sent['plant_status']:
            if not _finite_within(msg.applied_command, self.limit):
                raise PropertyViolation(f'plant: status applied_command {msg.applied_command!r}')
        for msg in sent['modal_sensor']:
            if msg.sequence != self.last_sample + 1:
                raise PropertyViolation(
                    f'plant: sample {msg.sequence} published after {self.last_sample}'
                )
            self.last_sample = msg.sequence

    def command(self, msg: AileronCommand, mode: str) -> None:
        msg = round_trip(self.sign(AILERON_COMMAND.name, msg, mode))
        self.call(
            self.node._on_command,
            msg,
            what=f'sample_sequence={msg.sample_sequence}, applied={msg.applied!r}',
        )
        self.check()

    def tick(self) -> None:
        self.call(self.node._advance)  # the real-time tick, or a lockstep timeout
        self.check()

    def play_run(self, run: Run) -> None:
        rng = random.Random(run.seed)
        node = self.node
        for _ in range(run.length):
            index = node._index
            if rng.random() < run.irregular:
                index = irregular_index(rng, index)
            if rng.random() < 0.97:  # else a deadline miss
                u = bad_value(rng) if rng.random() < run.bad else rng.uniform(-0.15, 0.15)
                mode = 'signed' if rng.random() < 0.95 else rng.choice(('unsigned', 'replayed'))
                self.command(AileronCommand(sample_sequence=index, applied=u), mode)
            if not self.lockstep or rng.random() < 0.03:
                self.tick()

    def play_event(self, event: Event) -> None:
        node = self.node
        current = max(node._index, 0)
        if event.kind == 'command':
            event.msg.sample_sequence = resolve(event.index, current)
            self.command(event.msg, event.auth)
        elif event.kind == 'supervisor_status':
            event.msg.sample_index = resolve(event.index, current)
            msg = round_trip(self.sign(SUPERVISOR_STATUS.name, event.msg, event.auth))
            self.call(node._on_supervisor_status, msg)
            self.check()
        elif event.kind == 'release':
            event.msg.sample_index = resolve(event.index, current + 1)
            msg = round_trip(self.sign(STORES_RELEASE.name, event.msg, event.auth))
            self.call(node._on_stores_release, msg)
            self.check()
        elif event.kind == 'tick':
            self.tick()
        elif event.kind == 'watchdog':
            self.call(node._lockstep_watchdog if self.lockstep else node._on_tick)
            self.check()


class _Future:
    """A SetControllerMode call the harness answers (``mode_answer`` events)."""

    def __init__(self) -> None:
        self.callbacks: list[Callable[[Any], None]] = []
        self.response: Any = None

    def add_done_callback(self, callback: Callable[[Any], None]) -> None:
        self.callbacks.append(callback)

    def result(self) -> Any:
        return self.response


class _ModeClient:
    """Stands in for the supervisor's SetControllerMode client: always ready, never sends."""

    def __init__(self) -> None:
        self.pending: list[_Future] = []

    def service_is_ready(self) -> bool:
        return True

    def call_async(self, request: Any) -> _Future:
        serialize_message(request)
        future = _Future()
        self.pending.append(future)
        return future


class SupervisorBench(Bench):
    """The supervisor: sensor, commands, flight conditions, plant status, release requests."""

    node_name = 'supervisor'

    def build(self, context: Context, overrides: list[Parameter]) -> Node:
        from flutter_supervisor.supervisor_node import SupervisorNode  # noqa: PLC0415

        node = SupervisorNode(context=context, parameter_overrides=overrides, **NODE_OPTIONS)
        self.client = _ModeClient()
        node._mode_client = self.client
        self.sequence = -1
        return node

    def after(self) -> None:
        """Its diagnostics must stay publishable whatever came in."""
        self.call(self.node._publish_diagnostics)
        self.taken()

    def sample(self, msg: ModalSensorSample) -> None:
        msg = round_trip(msg)
        self.call(self.node._on_sample, msg, what=f'sequence={msg.sequence}, y={msg.y!r}')
        self.sequence = msg.sequence
        self.taken()

    def play_run(self, run: Run) -> None:
        rng = random.Random(run.seed)
        for k in range(run.length):
            sequence = next_index(rng, run, self.sequence)
            y = bad_value(rng) if rng.random() < run.bad else rng.gauss(0.0, 0.05)
            self.sample(ModalSensorSample(sequence=sequence, y=y))
            if rng.random() < 0.9:
                command = AileronCommand(
                    sample_sequence=sequence,
                    applied=0.0,
                    saturated=rng.random() < 0.3,
                    mode=rng.choice((0, 1, 2, 1, 1)),
                    fallback=rng.random() < 0.05,
                )
                msg = round_trip(self.sign(AILERON_COMMAND.name, command, 'signed'))
                self.call(self.node._on_command, msg)
            if k % 50 == 0:
                condition = FlightCondition(
                    sample_index=sequence, speed_ratio=0.9 + k * 1e-3, dt=0.01
                )
                self.call(self.node._on_condition, round_trip(condition))
        self.after()

    def play_event(self, event: Event) -> None:
        node = self.node
        current = max(self.sequence, 0)
        if event.kind == 'sensor':
            event.msg.sequence = resolve(event.index, self.sequence + 1)
            self.sample(event.msg)
        elif event.kind == 'command':
            event.msg.sample_sequence = resolve(event.index, current)
            msg = round_trip(self.sign(AILERON_COMMAND.name, event.msg, event.auth))
            self.call(node._on_command, msg)
        elif event.kind == 'condition':
            event.msg.sample_index = resolve(event.index, current)
            self.call(node._on_condition, round_trip(event.msg))
        elif event.kind == 'plant_status':
            event.msg.sample_index = resolve(event.index, current)
            self.call(node._on_plant_status, round_trip(event.msg))
        elif event.kind == 'release_request':
            request = round_trip(self.sign(RELEASE_STORES_SERVICE, event.msg, event.auth))
            response = self.call(
                node._on_release_request,
                request,
                ReleaseStores.Response(),
            )
            serialize_message(response)
        elif event.kind == 'mode_answer':
            if self.client.pending:
                future = self.client.pending.pop(0)
                future.response = event.msg
                for callback in future.callbacks:
                    self.call(callback, future)
            self.call(node._maybe_switch_mode)
        elif event.kind == 'watch_graph' and self.secured:
            self.call(node._watch_graph)
        self.after()


# -- configurations per node ------------------------------------------------------------------
STR_PARAMS = st.fixed_dictionaries(
    {
        'mode': st.sampled_from(('open_loop', 'fixed_gain', 'adaptive')),
        'actuator_limit': st.sampled_from((0.1, 0.1, 0.05, 1.0)),
    }
)
PLANT_PARAMS = st.fixed_dictionaries(
    {
        'lockstep': st.booleans(),
        'lockstep_supervisor_gate': st.booleans(),
        'loss_action': st.sampled_from(('hold', 'zero')),
        'actuator_limit': st.sampled_from((0.1, 0.1, 0.05, 1.0)),
        'speed_ratio': st.sampled_from((0.9, 1.0, 1.3)),
        'structural_limit': st.sampled_from((10.0, 10.0, 0.0, 1.0)),
        'wait_for_subscribers': st.just(0),
        'startup_settle': st.just(0.0),
    }
)
SUPERVISOR_PARAMS = st.fixed_dictionaries(
    {
        'stores_release_time': st.sampled_from((-1.0, 0.0, 0.5, 1e6)),
        'adaptive_onset_speed_ratio': st.sampled_from((0.0, 1.0, 0.5)),
        'event_lead_samples': st.sampled_from((1, 50, 100000)),
        'watch_window_samples': st.sampled_from((1, 100)),
        'controller_loss_samples': st.sampled_from((1, 10)),
    }
)
TARGETS: dict[str, tuple[type[Bench], st.SearchStrategy, st.SearchStrategy]] = {
    'str': (StrBench, STR_PARAMS, STR_EVENTS),
    'plant': (PlantBench, PLANT_PARAMS, PLANT_EVENTS),
    'supervisor': (SupervisorBench, SUPERVISOR_PARAMS, SUPERVISOR_EVENTS),
}


@contextlib.contextmanager
def ros_context() -> Iterator[Context]:
    """A private rclpy context in a leased domain of its own (no traffic with other runs)."""
    lease = acquire_domain(DEFAULT_DOMAINS, timeout=60.0)
    context = Context()
    try:
        rclpy.init(context=context, domain_id=lease.domain_id)
        yield context
    finally:
        rclpy.try_shutdown(context=context)
        lease.release()


@contextlib.contextmanager
def test_keystore(secured: bool) -> Iterator[Path | None]:
    """A fresh keystore with every identity's key (secured), or None."""
    if not secured:
        yield None
        return
    with tempfile.TemporaryDirectory(prefix='fuzz_nodes_keys_') as folder:
        keystore = Path(folder) / 'keys'
        write_keystore(keystore)
        yield keystore


def hypothesis_test(
    node: str, context: Context, keystore: Path | None, tally: Tally, *, run_scale: float = 1.0
) -> Callable[[], None]:
    """A hypothesis test: one fresh ``node`` per example, fed one drawn event list."""
    bench_class, params, events = TARGETS[node]

    @given(params=params, events=events)
    def check_node(params: dict[str, Any], events: list[Event | Run]) -> None:
        bench = bench_class(context, keystore, tally, **params)
        try:
            bench.play(events, run_scale=run_scale)
        finally:
            bench.close()
        tally.examples += 1

    return check_node


def drive(
    node: str,
    runs: int,
    *,
    seed: int = 0,
    secured: bool = False,
    batch: int = 50,
    run_scale: float = 1.0,
    max_seconds: float = math.inf,
    context: Context | None = None,
) -> Tally:
    """At least ``runs`` handler calls on fresh ``node`` benches, hypothesis batch by batch.

    ``run_scale`` multiplies the length of every drawn run (volume per node built);
    ``max_seconds`` stops after the batch that passes it, short of ``runs``.
    """
    tally = Tally()
    deadline = time.monotonic() + max_seconds
    with contextlib.ExitStack() as stack:
        ctx = context or stack.enter_context(ros_context())
        keystore = stack.enter_context(test_keystore(secured))
        k = 0
        while tally.inputs < runs and time.monotonic() < deadline:
            test = hypothesis_test(node, ctx, keystore, tally, run_scale=run_scale)
            test = settings(
                max_examples=batch,
                deadline=None,
                database=None,
                suppress_health_check=list(HealthCheck),
                # No explain phase: its tracer turns an OverflowError in rclpy's C code into a
                # SystemError on replay, and hypothesis then reports a flaky failure.
                phases=(Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink),
            )(test)
            hypothesis_seed(seed * 100_003 + k)(test)()
            k += 1
    return tally


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='fuzz_nodes.py', description=__doc__.split('\n')[0])
    parser.add_argument('--node', choices=(*TARGETS, 'all'), default='all')
    parser.add_argument('--runs', type=int, default=1000, help='handler calls per node (at least)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--secured', action='store_true', help='signed inputs, test keystore')
    parser.add_argument('--batch', type=int, default=50, help='hypothesis examples per batch')
    parser.add_argument('--run-scale', type=float, default=1.0, help='length factor of drawn runs')
    parser.add_argument(
        '--max-seconds', type=float, default=math.inf, help='stop after the batch past this'
    )
    args = parser.parse_args(argv)
    nodes = list(TARGETS) if args.node == 'all' else [args.node]
    for node in nodes:
        start = time.monotonic()
        cpu = time.process_time()
        tally = drive(
            node,
            args.runs,
            seed=args.seed,
            secured=args.secured,
            batch=args.batch,
            run_scale=args.run_scale,
            max_seconds=args.max_seconds,
        )
        mode = 'secured' if args.secured else 'unsecured'
        print(
            f'fuzz_nodes {node} ({mode}): {tally.inputs} handler calls in {tally.examples} '
            f'examples ({tally.nodes} nodes), {tally.published} messages published'
            + (
                f', {tally.answered} samples answered, {tally.rejected} rejected'
                if node == 'str'
                else ''
            )
            + (
                f', {tally.accepted_auth} control messages verified, {tally.refused_auth} refused'
                if args.secured
                else ''
            )
            + f'; {time.monotonic() - start:.1f} s wall, {time.process_time() - cpu:.1f} s CPU'
            ' (this process); no violation',
            flush=True,
        )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
