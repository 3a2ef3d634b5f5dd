"""A flood of duplicate sensor samples must not starve the real ones (real-time graph, DDS).

Seen before the fix: 1000 duplicates in 0.1 s were each rejected with their own WARN line,
ahead of the new samples in arrival order; real samples then waited up to 462 ms and the
plant counted 56 deadline misses. Rejection is now a counter and one summary line per second.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from graph_harness import run_graph
from rclpy.node import Node

from flutter_bringup.runner import NodeProcess
from flutter_msgs.msg import ModalSensorSample
from flutter_node_common.graph import MODAL_SENSOR, qos_for

FLOOD = 1000
FLOOD_SECONDS = 0.1
#: The plant may miss at most this many deadlines because of the flood.
MISS_BOUND = 1


@pytest.mark.timeout(120)
def test_duplicate_flood_costs_at_most_one_deadline_miss(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    flood_sent: list[float] = []

    def flood(nodes: dict[str, NodeProcess], node: Node, seen: dict) -> None:
        publisher = node.create_publisher(
            ModalSensorSample, MODAL_SENSOR.name, qos_for(MODAL_SENSOR)
        )

        def worker() -> None:
            deadline = time.monotonic() + 60.0
            while len(seen.get('aileron_command', [])) < 300 and time.monotonic() < deadline:
                time.sleep(0.02)
            old = seen['modal_sensor'][-1].sequence  # a real sample the STR has answered
            start = time.monotonic()
            for k in range(FLOOD):
                publisher.publish(ModalSensorSample(sequence=old, y=0.0))
                pause = start + FLOOD_SECONDS * (k + 1) / FLOOD - time.monotonic()
                if pause > 0.0:
                    time.sleep(pause)
            flood_sent.append(time.monotonic() - start)

        threading.Thread(target=worker, daemon=True).start()

    run = run_graph(
        'constant_speed',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        on_started=flood,
        overrides={'duration': 8.0, 'lockstep': False},
    )
    assert run.result.ok, run.result.failures
    assert flood_sent and flood_sent[0] < 0.5, f'flood took {flood_sent} s to send'
    states = run.of('str_state')
    assert max(s.rejected_samples for s in states) >= FLOOD * 0.95  # the flood arrived
    misses = max(s.deadline_misses for s in run.of('plant_status'))
    assert misses <= MISS_BOUND, f'{misses} deadline misses during the flood'
    log = (run.result.run_dir / 'logs' / 'str.log').read_text()
    assert log.count('out-of-order sensor samples dropped') <= 3, 'rejections not summarised'
