"""What one chaos trial did, read from its bags: detection, fail-safe, rejoin and recording loss.

A trial (:mod:`flutter_bringup.chaos`) SIGKILLs one node of a real-time run at a known wall
time and starts it again. Everything here is measured from the run's bags (the first one
recovered with ``bag_recover`` if its recorder was killed) and the trial's kill record, in
plant samples of 10 ms. The definitions, for the first sample the dead node left unserved:

* **STR killed.** ``L`` is the last sample its commands answered (every command of the
  killed STR is stamped before the kill), so the loss is at sample ``L + 1``: the first answer
  that never comes. The plant notices it at the next tick: the answer to ``L + 1`` missed its
  deadline, and the plant publishes a holding ``PlantStatus`` with ``sample_index`` ``L + 2``
  (``plant_detect``: 1 sample). The supervisor declares ``ACTION_CONTROLLER_LOST`` once more
  than ``controller_loss_samples`` (10) samples went without a command (``sup_detect``).
* **Fail-safe.** The command the plant applies without its controller (``loss_action``):
  ``hold`` keeps the last applied command from the first miss on; ``zero`` puts the aileron to
  neutral once ``loss_after_samples`` (10) misses in a row declare the controller lost. Its
  sample is the first holding status from which that command is in force (the held value, or
  exactly 0).
* **Rejoin.** The restarted node's first output (command, sample, status, bag message), in
  seconds of wall time after it was started again, and the samples its outage lasted.
* **Bag loss.** Sensor samples missing within each bag, and, for a killed recorder, the
  samples between the last one the recovered bag keeps and the kill (lost by the kill) and
  between the two bags (not recorded while no recorder ran).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from rosbags.highlevel import AnyReader

from flutter_msgs.msg import AileronCommand, SupervisorEvent
from flutter_recorder.recover import recover_bag
from flutter_recorder.typestore import build_typestore

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

__all__ = [
    'BagStreams',
    'KillRecord',
    'TrialMetrics',
    'analyse_trial',
    'read_bags',
]

NAN = math.nan
#: Samples at the end of the run whose answers judge that the loop recovered.
RECOVERY_WINDOW = 100
#: Share of the last RECOVERY_WINDOW samples the STR must have answered.
RECOVERY_ANSWERED = 0.95

_SENSOR = 'flutter_msgs/msg/ModalSensorSample'
_COMMAND = 'flutter_msgs/msg/AileronCommand'
_PLANT_STATUS = 'flutter_msgs/msg/PlantStatus'
_SUP_STATUS = 'flutter_msgs/msg/SupervisorStatus'
_EVENT = 'flutter_msgs/msg/SupervisorEvent'
_DIAGNOSTICS = 'diagnostic_msgs/msg/DiagnosticArray'
_WANTED = (_SENSOR, _COMMAND, _PLANT_STATUS, _SUP_STATUS, _EVENT, _DIAGNOSTICS)


class Sample(NamedTuple):
    log_ns: int
    sequence: int
    stamp_ns: int
    bag: int  # index of the bag folder (0: the first)


class Command(NamedTuple):
    log_ns: int
    sample: int
    stamp_ns: int
    mode: int


class Status(NamedTuple):
    log_ns: int
    sample: int
    holding: bool
    applied: float


class Event(NamedTuple):
    log_ns: int
    action: int
    sample: int


class Diagnostic(NamedTuple):
    log_ns: int
    name: str
    values: dict[str, str]


@dataclass
class BagStreams:
    """The messages of a run's bags that the analysis needs, in log-time order."""

    sensor: list[Sample] = field(default_factory=list)
    commands: list[Command] = field(default_factory=list)
    plant_status: list[Status] = field(default_factory=list)
    sup_status: list[Status] = field(default_factory=list)  # holding/applied unused
    events: list[Event] = field(default_factory=list)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    divergence_sample: int = -1  # the plant's structural-limit verdict (PlantStatus)


@dataclass(frozen=True)
class KillRecord:
    """What the trial runner did, on the system clock [ns] (the real-time run's stamps)."""

    node: str
    kill_ns: int
    restart_ns: int
    #: The newest sensor sample stamped before the kill, as the trial's own watcher saw it.
    kill_sample: int


@dataclass
class TrialMetrics:
    """One row of the campaign's table; NaN where a quantity does not apply to the node."""

    node: str
    kill_sample: int = -1
    loss_sample: float = NAN
    plant_detect: float = NAN  # samples from the loss to the plant's first holding status
    sup_detect: float = NAN  # samples from the loss to ACTION_CONTROLLER_LOST
    failsafe: float = NAN  # samples from the loss to the fail-safe command in force
    failsafe_after_sup: float = NAN  # failsafe - sup_detect
    rejoin_s: float = NAN  # wall time from the restart to the new node's first output
    outage_samples: float = NAN  # samples the node's output was missing
    first_mode: float = NAN  # restarted STR: mode of its first command
    fixed_before_adaptive: float = NAN  # restarted STR: fixed-gain commands before adaptive
    readapted: float = NAN  # restarted STR: switched to adaptive again (1/0)
    str_took_up_plant: float = NAN  # restarted plant: share of its samples the STR answered
    sup_took_up_plant: float = NAN  # restarted plant: the supervisor answered its samples (1/0)
    bag_gap_samples: int = 0  # sensor samples missing inside the bags
    bag_tail_lost: float = NAN  # killed recorder: samples before the kill the bag lost
    bag_outage_samples: float = NAN  # killed recorder: samples between the two bags
    bag_recovered: float = NAN  # killed recorder: the first bag recovered and readable (1/0)
    bag_recovered_messages: float = NAN
    recovered: bool = False  # the loop is whole again at the end (see analyse_trial)
    natural_miss_run: int = 0  # longest run of deadline misses before the kill
    lost_before_kill: int = 0  # ACTION_CONTROLLER_LOST before the kill (false alarms)
    intrusion_events: int = 0
    diverged: bool = False
    diverged_after_loss: float = NAN  # samples from the loss to the structural limit
    notes: str = ''

    def row(self) -> dict[str, Any]:
        """The metrics as a flat mapping (a table row)."""
        return asdict(self)


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def read_bags(folders: Sequence[Path]) -> BagStreams:
    """The analysed messages of every bag folder, in order of log time."""
    streams = BagStreams()
    store = build_typestore()
    for index, folder in enumerate(folders):
        with AnyReader([folder], default_typestore=store) as reader:
            conns = [c for c in reader.connections if c.msgtype in _WANTED]
            for conn, log_ns, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.msgtype == _SENSOR:
                    stamp = _stamp_ns(msg.header.stamp)
                    streams.sensor.append(Sample(log_ns, int(msg.sequence), stamp, index))
                elif conn.msgtype == _COMMAND:
                    stamp = _stamp_ns(msg.header.stamp)
                    command = Command(log_ns, int(msg.sample_sequence), stamp, int(msg.mode))
                    streams.commands.append(command)
                elif conn.msgtype == _PLANT_STATUS:
                    status = Status(
                        log_ns,
                        int(msg.sample_index),
                        bool(msg.holding_command),
                        float(msg.applied_command),
                    )
                    streams.plant_status.append(status)
                    if msg.diverged and streams.divergence_sample < 0:
                        streams.divergence_sample = int(msg.divergence_sample)
                elif conn.msgtype == _SUP_STATUS:
                    streams.sup_status.append(Status(log_ns, int(msg.sample_index), False, NAN))
                elif conn.msgtype == _EVENT:
                    event = Event(log_ns, int(msg.action), int(msg.sample_index))
                    streams.events.append(event)
                else:
                    for status in msg.status:
                        values = {kv.key: kv.value for kv in status.values}
                        streams.diagnostics.append(Diagnostic(log_ns, status.name, values))
    for name in ('sensor', 'commands', 'plant_status', 'sup_status', 'events', 'diagnostics'):
        getattr(streams, name).sort(key=lambda m: m.log_ns)
    return streams


def _epochs(sensor: Iterable[Sample]) -> list[list[Sample]]:
    """The sensor samples of each plant (a sequence that goes down is a new plant)."""
    epochs: list[list[Sample]] = [[]]
    for sample in sensor:
        if epochs[-1] and sample.sequence < epochs[-1][-1].sequence:
            epochs.append([])
        epochs[-1].append(sample)
    return epochs


def _missing(samples: Sequence[Sample]) -> int:
    """Samples missing between the first and the last of one plant in one bag."""
    if not samples:
        return 0
    sequences = {s.sequence for s in samples}
    return max(sequences) - min(sequences) + 1 - len(sequences)


def _longest_run(indices: Iterable[int]) -> int:
    longest = run = 0
    previous = None
    for index in sorted(set(indices)):
        run = run + 1 if previous is not None and index == previous + 1 else 1
        longest = max(longest, run)
        previous = index
    return longest


def _first(values: Iterable[float]) -> float:
    return next(iter(values), NAN)


def analyse_trial(
    record: KillRecord,
    bag_folders: Sequence[Path],
    *,
    loss_action: str,
    plant_exit: int | None,
    nodes_running: bool,
) -> TrialMetrics:
    """Measure one trial from its bags; a killed recorder's bag is recovered first.

    ``nodes_running`` says that every node (the restarted one included) was still running when
    the run ended. The loop counts as recovered when it was, the plant did not diverge, the
    restarted node produced output, the plant had the STR's answer in time for at least 95 %
    of its last 100 samples, and a restarted STR was switched to adaptive again.
    """
    metrics = TrialMetrics(node=record.node, kill_sample=record.kill_sample)
    if record.node == 'recorder' and bag_folders:
        try:
            result = recover_bag(bag_folders[0])
            metrics.bag_recovered_messages = result.messages if result.recovered else NAN
            metrics.bag_recovered = 1.0
        except Exception as error:  # the trial's verdict: not recoverable
            metrics.bag_recovered = 0.0
            metrics.notes = f'recovery failed: {error}'
            return metrics
    try:
        streams = read_bags([f for f in bag_folders if f.is_dir()])
    except Exception as error:  # a bag no reader takes: the verdict
        metrics.notes = f'bag unreadable: {error}'
        if record.node == 'recorder':
            metrics.bag_recovered = 0.0
        return metrics
    metrics.diverged = plant_exit == 3  # EXIT_DIVERGED
    epochs = _epochs(streams.sensor)
    for epoch in epochs:
        for bag in {s.bag for s in epoch}:
            metrics.bag_gap_samples += _missing([s for s in epoch if s.bag == bag])
    before_kill = [s for s in streams.plant_status if s.log_ns < record.kill_ns]
    metrics.natural_miss_run = _longest_run(s.sample for s in before_kill if s.holding)
    metrics.lost_before_kill = sum(
        1
        for e in streams.events
        if e.action == SupervisorEvent.ACTION_CONTROLLER_LOST and e.log_ns < record.kill_ns
    )
    metrics.intrusion_events = sum(
        1 for e in streams.events if e.action == SupervisorEvent.ACTION_INTRUSION
    )
    analyse = {
        'str': _str_trial,
        'plant': _plant_trial,
        'supervisor': _supervisor_trial,
        'recorder': _recorder_trial,
    }[record.node]
    output_seen = analyse(metrics, record, streams, epochs, loss_action)
    if streams.divergence_sample >= 0 and math.isfinite(metrics.loss_sample):
        metrics.diverged_after_loss = streams.divergence_sample - metrics.loss_sample
    last = epochs[-1]
    if last:
        # The plant's view: it publishes a holding status for every sample whose answer
        # missed its deadline (the bag may lack an answer a restarted recorder matched late).
        window = {s.sequence for s in last[-RECOVERY_WINDOW:]}
        first_log = last[0].log_ns
        missed = {s.sample for s in streams.plant_status if s.holding and s.log_ns >= first_log}
        share = 1.0 - len(window & missed) / len(window)
    else:
        share = 0.0
    metrics.recovered = bool(
        nodes_running
        and output_seen
        and not metrics.diverged
        and share >= RECOVERY_ANSWERED
        and (record.node != 'str' or metrics.readapted == 1.0)
    )
    if share < RECOVERY_ANSWERED:
        metrics.notes += f' {100 * share:.0f} % of the last samples answered in time;'
    return metrics


def _str_trial(
    m: TrialMetrics, record: KillRecord, streams: BagStreams, epochs: list, loss_action: str
) -> bool:
    old = [c for c in streams.commands if c.stamp_ns < record.kill_ns]
    new = [c for c in streams.commands if c.stamp_ns >= record.restart_ns]
    if not old:
        m.notes += ' no command before the kill;'
        return False
    last_answer = max(c.sample for c in old)
    loss = last_answer + 1
    m.loss_sample = loss
    holding = [s for s in streams.plant_status if s.holding and s.sample >= loss + 1]
    plant_detect = _first(s.sample for s in holding)
    m.plant_detect = plant_detect - loss
    m.sup_detect = (
        _first(
            e.sample
            for e in streams.events
            if e.action == SupervisorEvent.ACTION_CONTROLLER_LOST and e.sample >= loss
        )
        - loss
    )
    if loss_action == 'zero':
        failsafe = _first(s.sample for s in holding if s.applied == 0.0)
    else:
        failsafe = plant_detect  # the held command is in force from the first miss
    m.failsafe = failsafe - loss
    m.failsafe_after_sup = m.failsafe - m.sup_detect
    if not new:
        m.notes += ' the restarted STR never answered;'
        return False
    m.rejoin_s = (new[0].stamp_ns - record.restart_ns) / 1e9
    m.outage_samples = new[0].sample - loss
    m.first_mode = new[0].mode
    modes = [c.mode for c in new]
    adaptive = AileronCommand.MODE_ADAPTIVE
    m.fixed_before_adaptive = modes.index(adaptive) if adaptive in modes else len(modes)
    before = modes[: int(m.fixed_before_adaptive)]
    if any(mode != AileronCommand.MODE_FIXED_GAIN for mode in before):
        m.notes += ' a restarted STR command before adaptive was not fixed gain;'
    m.readapted = 1.0 if adaptive in modes else 0.0
    return True


def _plant_trial(
    m: TrialMetrics, record: KillRecord, streams: BagStreams, epochs: list, loss_action: str
) -> bool:
    if len(epochs) < 2 or not epochs[1]:  # the old plant and the new one
        m.notes += ' no sample of the restarted plant;'
        return False
    m.loss_sample = epochs[0][-1].sequence + 1 if epochs[0] else NAN
    first_new = epochs[1][0]
    m.rejoin_s = (first_new.stamp_ns - record.restart_ns) / 1e9
    new_samples = {s.sequence for s in epochs[1]}
    answered = {c.sample for c in streams.commands if c.log_ns >= first_new.log_ns}
    m.str_took_up_plant = len(new_samples & answered) / len(new_samples)
    statuses = {s.sample for s in streams.sup_status if s.log_ns >= first_new.log_ns}
    restarts_seen = any(
        d.values.get('plant_restarts', '0') != '0'
        for d in streams.diagnostics
        if d.name == 'flutter_str: loop'
    )
    m.sup_took_up_plant = 1.0 if restarts_seen and statuses & new_samples else 0.0
    return True


def _supervisor_trial(
    m: TrialMetrics, record: KillRecord, streams: BagStreams, epochs: list, loss_action: str
) -> bool:
    old = [s for s in streams.sup_status if s.log_ns < record.kill_ns]
    new = [s for s in streams.sup_status if s.log_ns >= record.restart_ns]
    if old:
        m.loss_sample = max(s.sample for s in old) + 1
    if not new:
        m.notes += ' the restarted supervisor published no status;'
        return False
    m.rejoin_s = (new[0].log_ns - record.restart_ns) / 1e9
    if old:
        m.outage_samples = new[0].sample - m.loss_sample
    return True


def _recorder_trial(
    m: TrialMetrics, record: KillRecord, streams: BagStreams, epochs: list, loss_action: str
) -> bool:
    first = [s for s in streams.sensor if s.bag == 0]
    second = [s for s in streams.sensor if s.bag == 1]
    if first:
        m.loss_sample = first[-1].sequence + 1
        m.bag_tail_lost = max(0, record.kill_sample - first[-1].sequence)
    if not second:
        m.notes += ' the restarted recorder recorded no sample;'
        return False
    m.rejoin_s = (second[0].log_ns - record.restart_ns) / 1e9
    if first:
        m.bag_outage_samples = second[0].sequence - first[-1].sequence - 1
    return True
