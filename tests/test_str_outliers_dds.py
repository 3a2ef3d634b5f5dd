"""One sensor outlier reaches the real STR node over DDS, in adaptive mode.

The test process is the plant, as an outside engineer's would be: it steps
``flutter_core.ReducedOrderPlant`` at 1.3 Vf in lockstep with the STR node (a separate process
started from the installed workspace), publishing each ``modal_sensor`` sample and waiting for
the ``aileron_command`` that answers it. At t = 10 s one sample carries a spike; the plant's
true output is untouched, so the run and its twin without the spike (same seed) differ only by
what the STR did with the spike. J/Xi is computed over the 15 s after it.
"""

from __future__ import annotations

import math
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flutter_core.flight import FlightCondition, StoresConfiguration
from flutter_core.models import DEFAULT_NOISE, innovation_model
from flutter_core.plant import ReducedOrderPlant
from flutter_msgs.msg import AileronCommand, ModalSensorSample, StrState, SupervisorEvent
from flutter_node_common.graph import (
    AILERON_COMMAND,
    DIAGNOSTICS_TOPIC,
    MODAL_SENSOR,
    STR_STATE,
    SUPERVISOR_EVENTS,
    qos_for,
)

SPIKE_AT = 1000  # t = 10 s
WINDOW = 1500  # the 15 s after the spike
SEED = 3
Q0 = 0.271  # lambda'^2 / b0_bar of the default design (lambda = 1)
#: J/Xi with the spike may exceed the twin's by this much. A spike the gate lets through (1 g)
#: is believed by the law, which answers with one saturated command in any mode (fixed gains
#: pay the same, 1.47 against 0.99 in the core test); the safeguards keep it at that.
COST_BOUND = 0.6
#: Gate and robust update switched off: the health monitor alone catches the wrecked estimate
#: and re-learns from the fallback theta (core test: 2.47 against 1.02).
FALLBACK_COST_BOUND = 2.0

INSTALL = Path(__file__).resolve().parents[1] / 'ros2_ws/install'
STR_EXE = INSTALL / 'flutter_str_node/lib/flutter_str_node/str'
SUPERVISOR_EXE = INSTALL / 'flutter_supervisor/lib/flutter_supervisor/supervisor'


def _drive(
    ros_domain: int,
    ros_env: dict,
    spike: float | None,
    params: dict[str, Any],
    *,
    with_supervisor: bool = False,
) -> dict:
    args = [str(STR_EXE), '--ros-args', '-p', 'mode:=adaptive']
    for name, value in params.items():
        args += ['-p', f'{name}:={value}']
    proc = subprocess.Popen(args, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    supervisor = (
        subprocess.Popen(
            [str(SUPERVISOR_EXE), '--ros-args', '-p', 'adaptive_onset_speed_ratio:=0.0'],
            env=ros_env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        if with_supervisor
        else None
    )
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = Node('outlier_plant', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    commands: dict[int, AileronCommand] = {}
    states: list[StrState] = []
    diagnostics: list[Any] = []
    pub = node.create_publisher(ModalSensorSample, MODAL_SENSOR.name, qos_for(MODAL_SENSOR))
    node.create_subscription(
        AileronCommand,
        AILERON_COMMAND.name,
        lambda m: commands.__setitem__(m.sample_sequence, m),
        qos_for(AILERON_COMMAND),
    )
    node.create_subscription(StrState, STR_STATE.name, states.append, qos_for(STR_STATE))
    events: list[SupervisorEvent] = []
    node.create_subscription(
        SupervisorEvent, SUPERVISOR_EVENTS.name, events.append, qos_for(SUPERVISOR_EVENTS)
    )
    node.create_subscription(
        DiagnosticArray, DIAGNOSTICS_TOPIC.name, diagnostics.append, qos_for(DIAGNOSTICS_TOPIC)
    )
    plant = ReducedOrderPlant(
        condition=FlightCondition(1.3, StoresConfiguration.CARRIED), seed=SEED
    )
    n = SPIKE_AT + WINDOW
    y = np.full(n, math.nan)
    u = np.full(n, math.nan)
    try:
        deadline = time.monotonic() + 30.0
        readers = 2 if with_supervisor else 1
        while pub.get_subscription_count() < readers or (
            node.count_publishers(AILERON_COMMAND.name) < 1
        ):
            assert time.monotonic() < deadline, 'the STR node did not appear'
            executor.spin_once(timeout_sec=0.05)
        time.sleep(0.5)  # the command writer matches our reader
        for i in range(n):
            y[i] = plant.output
            measured = y[i] + (spike if spike is not None and i == SPIKE_AT else 0.0)
            pub.publish(ModalSensorSample(sequence=i, y=measured))
            wait_until = time.monotonic() + 5.0
            while i not in commands:
                assert time.monotonic() < wait_until, f'no command for sample {i}: STR went quiet'
                executor.spin_once(timeout_sec=0.01)
            u[i] = commands[i].applied
            plant.advance(u[i])
        for _ in range(50):  # the last states and diagnostics
            executor.spin_once(timeout_sec=0.02)
    finally:
        if supervisor is not None:
            supervisor.terminate()
            supervisor.wait(timeout=15)
        proc.terminate()
        log = proc.communicate(timeout=15)[0].decode(errors='replace')
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    xi = innovation_model(plant.model, DEFAULT_NOISE).xi
    phi = y[1:] + Q0 * u[:-1]
    window = phi[SPIKE_AT : SPIKE_AT + WINDOW]
    return {
        'commands': commands,
        'states': states,
        'diagnostics': diagnostics,
        'events': events,
        'cost': float(np.mean(window**2) / xi),
        'peak_y': float(np.max(np.abs(y[SPIKE_AT:]))),
        'log': log,
    }


def _fallback_reported(run: dict) -> bool:
    in_state = any(s.health == StrState.HEALTH_FALLBACK for s in run['states'])
    in_diagnostics = any(
        st.name == 'flutter_str: estimator' and st.level == b'\x02'
        for array in run['diagnostics']
        for st in array.status
    )
    return in_state and in_diagnostics


def _assert_answered_and_bounded(run: dict) -> None:
    commands = run['commands']
    assert sorted(commands) == list(range(SPIKE_AT + WINDOW)), 'a sample got no command'
    assert all(math.isfinite(c.applied) and abs(c.applied) <= 0.1 for c in commands.values())


@pytest.mark.timeout(240)
def test_spikes_in_adaptive_mode(ros_domain: int, ros_env: dict) -> None:
    """NaN, inf, 1e30, 1e6 and 10 g are gated; 1 g passes the gate, the robust update absorbs it.

    Every sample, the bad one included, is answered with a finite command within the limit.
    """
    clean = _drive(ros_domain, ros_env, None, {})
    _assert_answered_and_bounded(clean)
    for spike in (math.nan, math.inf, 1e30, 1e6, 10.0, 1.0):
        run = _drive(ros_domain, ros_env, spike, {})
        _assert_answered_and_bounded(run)
        assert run['peak_y'] < 0.5, f'spike {spike}: loop not stable'
        assert run['cost'] <= clean['cost'] + COST_BOUND, (spike, run['cost'], clean['cost'])
        gated = max(s.gated_samples for s in run['states'])
        assert gated == (0 if spike == 1.0 else 1), (spike, gated)
        spiked = next(s for s in run['states'] if s.sample_index == SPIKE_AT)
        if spike == 1.0:
            assert spiked.update_weight == 0.0  # a gross error: kept out of the estimator
        else:
            assert spiked.sample_gated
        assert not any(s.health == StrState.HEALTH_FALLBACK for s in run['states'])


@pytest.mark.timeout(120)
def test_fallback_is_reported_when_only_the_health_monitor_stands(
    ros_domain: int, ros_env: dict
) -> None:
    """Gate and robust update off: 1e30 wrecks the estimate, the monitor falls back, says so."""
    bare = {'y_limit': 0.0, 'rate_limit': 0.0, 'huber_k': 0.0, 'reject_k': 0.0}
    clean = _drive(ros_domain, ros_env, None, bare)
    run = _drive(ros_domain, ros_env, 1e30, bare, with_supervisor=True)
    _assert_answered_and_bounded(run)
    assert run['peak_y'] < 0.5
    assert run['cost'] <= clean['cost'] + FALLBACK_COST_BOUND
    assert _fallback_reported(run)
    assert any(c.fallback for c in run['commands'].values())
    assert 'health monitor: ' in run['log']
    # ... and the supervisor relays it (SupervisorEvent), as the flight-management side would.
    actions = [e.action for e in run['events']]
    assert SupervisorEvent.ACTION_STR_FALLBACK in actions, actions
