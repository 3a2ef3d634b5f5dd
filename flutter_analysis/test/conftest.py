"""Fixtures of the flutter_analysis tests: synthetic runs written as real run folders.

Also makes ``flutter_analysis``, ``flutter_core``, ``flutter_recorder`` and the rclpy-free
modules of ``flutter_plant_node`` and ``flutter_supervisor`` (synth) importable when
they are not installed (plain pytest runs from the repository root, where the ament package
*directories* would otherwise resolve as empty namespace packages).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

_REPO = Path(__file__).resolve().parents[2]


def _importable(name: str) -> bool:
    try:
        module = importlib.import_module(name)
    except ImportError:
        return False
    return getattr(module, '__file__', None) is not None


for _package in (
    'flutter_analysis',
    'flutter_core',
    'flutter_recorder',
    'flutter_plant_node',
    'flutter_supervisor',
):
    if not _importable(_package):
        sys.modules.pop(_package, None)
        sys.path.insert(0, str(_REPO / _package))

from flutter_analysis.synth import SimulatedRun, simulate, write_run  # noqa: E402
from flutter_core.selftuner import ControllerMode  # noqa: E402
from flutter_recorder.typestore import build_typestore  # noqa: E402

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

SEED = 7


@pytest.fixture(scope='session')
def store() -> Typestore:
    """The project's typestore (flutter_msgs from the ament index)."""
    return build_typestore()


class Run:
    """A simulation and the run folder written from it."""

    def __init__(self, sim: SimulatedRun, folder: Path) -> None:
        self.sim, self.folder = sim, folder


def _write(
    factory: pytest.TempPathFactory,
    name: str,
    sim: SimulatedRun,
    store: Typestore,
    **kwargs: object,
) -> Run:
    folder = factory.mktemp('runs') / name
    return Run(sim, write_run(folder, sim, store=store, **kwargs))  # type: ignore[arg-type]


@pytest.fixture(scope='session')
def adaptive_run(tmp_path_factory: pytest.TempPathFactory, store: Typestore) -> Run:
    """1.3 Vf: fixed gain, adaptive from sample 100, stores released at sample 1200."""
    sim = simulate(steps=2400, seed=SEED, switch_at=100, release_at=1200)
    return _write(tmp_path_factory, 'adaptive', sim, store)


@pytest.fixture(scope='session')
def fixed_run(tmp_path_factory: pytest.TempPathFactory, store: Typestore) -> Run:
    """1.3 Vf, constant gains throughout (the paper's Fig. 1 run)."""
    sim = simulate(steps=1500, seed=SEED, initial_mode=ControllerMode.FIXED_GAIN)
    return _write(tmp_path_factory, 'fixed', sim, store)


@pytest.fixture(scope='session')
def str_run(tmp_path_factory: pytest.TempPathFactory, store: Typestore) -> Run:
    """1.3 Vf, adaptive from the start, same noise sample as ``fixed_run`` (Fig. 2)."""
    sim = simulate(steps=1500, seed=SEED, initial_mode=ControllerMode.ADAPTIVE)
    return _write(tmp_path_factory, 'str', sim, store)


@pytest.fixture(scope='session')
def onset_run(tmp_path_factory: pytest.TempPathFactory, store: Typestore) -> Run:
    """1.3 Vf, open loop for 1 s (flutter grows), then the STR switches on adaptive."""
    sim = simulate(steps=1500, seed=SEED, initial_mode=ControllerMode.OPEN_LOOP, switch_at=100)
    return _write(tmp_path_factory, 'onset', sim, store)


@pytest.fixture(scope='session')
def open_loop_run(tmp_path_factory: pytest.TempPathFactory, store: Typestore) -> Run:
    """1.3 Vf without control (the paper's Fig. 4)."""
    sim = simulate(steps=400, seed=SEED, initial_mode=ControllerMode.OPEN_LOOP)
    return _write(tmp_path_factory, 'open', sim, store)


@pytest.fixture(scope='session')
def faulty_run(tmp_path_factory: pytest.TempPathFactory, store: Typestore) -> Run:
    """Adaptive run with non-finite samples (dropped by the STR) and recording loss."""
    sim = simulate(
        steps=1200,
        seed=SEED,
        initial_mode=ControllerMode.ADAPTIVE,
        nan_samples=frozenset({300, 301}),  # gated by the STR and answered
        unanswered_samples=frozenset({800}),  # never reaches the STR: a deadline miss
    )
    return _write(tmp_path_factory, 'faulty', sim, store)
