"""The run verdict: the plant's PlantStatus, the sensor rule for older bags, the expectation."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from flutter_analysis.cli import main
from flutter_analysis.metrics import DIVERGENCE_LIMIT_G, Verdict
from flutter_analysis.report import plant_verdict
from flutter_analysis.synth import simulate, write_run
from flutter_core.selftuner import ControllerMode

if TYPE_CHECKING:
    from collections.abc import Callable

    from rosbags.typesys.store import Typestore

SEED = 7
STATUS = 'flutter_msgs/msg/PlantStatus'
#: PlantStatus before the plant had a structural limit: what an older bag holds.
_OLD_STATUS = """
std_msgs/Header header
uint64 sample_index
uint64 deadline_misses
uint64 late_commands
bool holding_command
string loss_action
float64 applied_command
"""


@pytest.fixture(scope='module')
def open_loop(tmp_path_factory: pytest.TempPathFactory, store: Typestore) -> Path:
    """Open loop at 1.3 Vf for 6 s: |y| passes 10 g at sample 328, rms y is 183 g."""
    sim = simulate(steps=600, seed=SEED, initial_mode=ControllerMode.OPEN_LOOP)
    assert np.flatnonzero(np.abs(sim.y) > DIVERGENCE_LIMIT_G)[0] == 328
    return write_run(tmp_path_factory.mktemp('runs') / 'open', sim, store=store)


def _rewrite_status(
    source: Path, target: Path, store: Typestore, make: Callable[[Any], tuple[Typestore, Any]]
) -> Path:
    """Copy the run folder ``source`` to ``target``, each PlantStatus replaced by ``make``'s."""
    shutil.copytree(source, target, ignore=shutil.ignore_patterns('bag', 'report'))
    with (
        AnyReader([source / 'bag']) as reader,
        Writer(target / 'bag', version=9, storage_plugin=StoragePlugin.MCAP) as writer,
    ):
        out = {}
        for conn in reader.connections:
            status_store = make(None)[0] if conn.msgtype == STATUS else store
            out[conn.id] = (
                writer.add_connection(conn.topic, conn.msgtype, typestore=status_store),
                status_store,
            )
        for conn, stamp, raw in reader.messages():
            connection, conn_store = out[conn.id]
            data = raw
            if conn.msgtype == STATUS:
                _, msg = make(reader.deserialize(raw, STATUS))
                data = conn_store.serialize_cdr(msg, STATUS)
            writer.write(connection, stamp, data)
    return target


def _plant_diverges_at(sample: int, store: Typestore) -> Callable[[Any], tuple[Typestore, Any]]:
    """PlantStatus with a 5 g structural limit that the plant says it crossed at ``sample``."""

    def make(msg: Any) -> tuple[Typestore, Any]:
        if msg is not None:
            msg.structural_limit = 5.0
            msg.diverged = msg.sample_index >= sample
            msg.divergence_sample = sample if msg.diverged else -1
            msg.divergence_time = sample * 0.01 if msg.diverged else float('nan')
        return store, msg

    return make


def _old_schema() -> Callable[[Any], tuple[Typestore, Any]]:
    old = get_typestore(Stores.ROS2_JAZZY)
    old.register(get_types_from_msg(_OLD_STATUS, STATUS))
    cls = old.types[STATUS]

    def make(msg: Any) -> tuple[Typestore, Any]:
        if msg is None:
            return old, None
        fields = (
            'header',
            'sample_index',
            'deadline_misses',
            'late_commands',
            'holding_command',
            'loss_action',
            'applied_command',
        )
        header = old.types['std_msgs/msg/Header'](
            stamp=old.types['builtin_interfaces/msg/Time'](
                sec=msg.header.stamp.sec, nanosec=msg.header.stamp.nanosec
            ),
            frame_id=msg.header.frame_id,
        )
        values = {f: getattr(msg, f) for f in fields[1:]}
        return old, cls(header=header, **values)

    return make


def _expect(folder: Path, expect: str) -> None:
    path = folder / 'scenario.yaml'
    doc = yaml.safe_load(path.read_text())
    doc['expect'] = expect
    path.write_text(yaml.safe_dump(doc))


def _analyse(folder: Path) -> tuple[str, dict[str, Any]]:
    assert main([str(folder), '--no-figures']) == 0
    report = (folder / 'report' / 'report.md').read_text()
    metrics = json.loads((folder / 'report' / 'metrics.json').read_text())
    return report, metrics


def test_a_stable_run_says_so_first(fixed_run, tmp_path: Path) -> None:
    folder = tmp_path / 'fixed'
    shutil.copytree(fixed_run.folder, folder)
    report, metrics = _analyse(folder)
    assert report.splitlines()[0] == '# Run report: fixed: stable'
    assert metrics['verdict']['diverged'] is False
    assert metrics['verdict']['text'] == 'stable'
    assert 'diverged' not in report


def test_without_the_plants_fields_the_sensor_rule_gives_the_verdict(
    open_loop: Path, tmp_path: Path, store: Typestore
) -> None:
    """A bag older than PlantStatus.diverged: the first |y| > 10 g (simulate_closed_loop)."""
    folder = _rewrite_status(open_loop, tmp_path / 'old', store, _old_schema())
    report, metrics = _analyse(folder)
    assert report.splitlines()[0] == '# Run report: old: diverged at t = 3.28 s (sample 328)'
    verdict = metrics['verdict']
    assert (verdict['diverged'], verdict['sample'], verdict['source']) == (True, 328, 'sensor')
    assert verdict['t'] == pytest.approx(3.28)


def test_the_plants_own_verdict_wins_over_the_sensor_rule(
    open_loop: Path, tmp_path: Path, store: Typestore
) -> None:
    """The plant's 5 g limit was crossed at sample 250, before |y| reached 10 g (328)."""
    folder = _rewrite_status(open_loop, tmp_path / 'plant', store, _plant_diverges_at(250, store))
    assert plant_verdict(folder / 'bag') == Verdict(True, 250, 2.5, 'plant')
    report, metrics = _analyse(folder)
    assert report.splitlines()[0] == '# Run report: plant: diverged at t = 2.50 s (sample 250)'
    assert (metrics['verdict']['sample'], metrics['verdict']['source']) == (250, 'plant')


def test_a_plant_with_a_limit_it_never_crossed_is_stable(
    fixed_run, tmp_path: Path, store: Typestore
) -> None:
    folder = _rewrite_status(
        fixed_run.folder, tmp_path / 'limited', store, _plant_diverges_at(10**9, store)
    )
    assert plant_verdict(folder / 'bag') == Verdict(False, source='plant')


def test_the_figures_of_a_diverged_run_are_marked(open_loop: Path, tmp_path: Path) -> None:
    folder = tmp_path / 'open'
    shutil.copytree(open_loop, folder)
    report, metrics = _analyse(folder)
    assert metrics['rms_y'] > 100.0  # the divergence, not a regulation figure
    rms_line = next(line for line in report.splitlines() if line.startswith('- rms y'))
    assert rms_line.endswith('(diverged run: includes the divergence)')
    assert '| open loop, diverged |' in report


@pytest.mark.parametrize(
    ('expect', 'suffix', 'as_expected'),
    [
        ('diverged', ' (expected)', True),
        ('stable', ' (UNEXPECTED: the scenario expects stable)', False),
    ],
)
def test_the_scenarios_expectation_is_part_of_the_verdict(
    open_loop: Path, tmp_path: Path, expect: str, suffix: str, as_expected: bool
) -> None:
    folder = tmp_path / 'open'
    shutil.copytree(open_loop, folder)
    _expect(folder, expect)
    report, metrics = _analyse(folder)
    first = '# Run report: open: diverged at t = 3.28 s (sample 328)'
    assert report.splitlines()[0] == first + suffix
    assert metrics['verdict']['as_expected'] is as_expected
    assert metrics['verdict']['expect'] == expect


def test_a_run_meant_to_diverge_that_stayed_stable_says_so(fixed_run, tmp_path: Path) -> None:
    folder = tmp_path / 'fixed'
    shutil.copytree(fixed_run.folder, folder)
    _expect(folder, 'diverged')
    report, _ = _analyse(folder)
    assert report.splitlines()[0].endswith(': stable (UNEXPECTED: the scenario expects diverged)')
