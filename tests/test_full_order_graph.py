"""The full-order plant over DDS: the paper's Section III ramp protocol, per configuration."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
from graph_harness import run_graph

from flutter_bringup.full_order_campaign import configuration_overrides
from flutter_msgs.msg import AileronCommand

if TYPE_CHECKING:
    from pathlib import Path

ACTUATOR_LIMIT = 0.1

CONFIGURATIONS = [pytest.param(k, id=f'configuration {k}') for k in (1, 2, 3)]


@pytest.mark.timeout(240)
@pytest.mark.parametrize('configuration', CONFIGURATIONS)
def test_full_order_ramp_ends_stable_within_the_actuator_limit(
    configuration: int, ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    run = run_graph(
        'full_order_ramp',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        overrides={'duration': 35.0, **configuration_overrides(configuration)},
        wall_timeout=200.0,
    )
    assert run.result.ok, run.result.failures
    samples = sorted(
        (m for m in run.of('modal_sensor') if m.header.frame_id == 'flutter_mode'),
        key=lambda m: m.sequence,
    )
    commands = sorted(run.of('aileron_command'), key=lambda c: c.sample_sequence)
    y = np.array([m.y for m in samples])
    u = np.array([c.applied for c in commands])
    assert len(y) == 3501 and len(u) == 3501
    assert np.all(np.isfinite(y)) and np.max(np.abs(u)) <= ACTUATOR_LIMIT + 1e-12
    # Adaptive from V = Vf (t = 5 s) on.
    switch = next(c.sample_sequence for c in commands if c.mode == AileronCommand.MODE_ADAPTIVE)
    assert 490 <= switch <= 520, switch
    # Stable: in the hold at 1.3 Vf the output does not grow and is not saturating.
    rms = [float(np.sqrt(np.mean(y[k : k + 500] ** 2))) for k in (2500, 3000)]
    assert rms[1] < 2.0 * rms[0] + 1e-3, f'rms y grew {rms[0]:.3g} -> {rms[1]:.3g}'
    assert np.mean(np.abs(u[-500:]) >= ACTUATOR_LIMIT - 1e-12) < 0.05, 'saturating'
