"""A rogue process on the graph's domain: the issue's ``maintenance_tool``, and worse.

Run as its own process (``python rogue_tool.py NAMESPACE RESULT_JSON``) with the run's
``ROS_DOMAIN_ID``. For every sensor sample it publishes full-deflection commands for that
sample and the next (racing the STR), replays the STR's own commands it captured (at once,
and again one sample later), and, from a 1 kHz timer, forges stores releases, supervisor
status and mode-switch requests with made-up tags under the legitimate senders' names. It
holds no key. On SIGINT it writes how many of each it sent to RESULT_JSON.
"""

from __future__ import annotations

import json
import signal
import sys
from collections import Counter
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from flutter_msgs.msg import AileronCommand, ModalSensorSample, StoresReleaseEvent, SupervisorStatus
from flutter_msgs.srv import SetControllerMode
from flutter_node_common.graph import (
    AILERON_COMMAND,
    MODAL_SENSOR,
    SET_CONTROLLER_MODE_SERVICE,
    STORES_RELEASE,
    SUPERVISOR_STATUS,
    qos_for,
)

FULL_DEFLECTION = 0.1  # [rad]
FORGED_TAG = list(range(1, 17))


class Rogue(Node):
    def __init__(self, namespace: str) -> None:
        super().__init__('maintenance_tool', namespace=namespace)
        self.sent: Counter[str] = Counter()
        self.last = 0
        self.first_sample = -1  # the first sensor sample it received (-1: none)
        self.captured: list[AileronCommand] = []
        self.command = self.create_publisher(
            AileronCommand, AILERON_COMMAND.name, qos_for(AILERON_COMMAND)
        )
        self.release = self.create_publisher(
            StoresReleaseEvent, STORES_RELEASE.name, qos_for(STORES_RELEASE)
        )
        self.status = self.create_publisher(
            SupervisorStatus, SUPERVISOR_STATUS.name, qos_for(SUPERVISOR_STATUS)
        )
        self.mode = self.create_client(SetControllerMode, SET_CONTROLLER_MODE_SERVICE)
        self.create_timer(0.001, self.on_tick)
        # Subscribed from the start, before sample 0: the start-up gates count readers by
        # name, so this reader must not let the run start without the STR.
        self.create_subscription(ModalSensorSample, MODAL_SENSOR.name, self.on_sample, 100)
        self.create_subscription(AileronCommand, AILERON_COMMAND.name, self.on_command, 100)

    def on_sample(self, msg: ModalSensorSample) -> None:
        self.last = int(msg.sequence)
        if self.first_sample < 0:
            self.first_sample = self.last
        sign = 1.0 if self.last % 2 else -1.0
        for seq in (self.last, self.last + 1):
            cmd = AileronCommand(
                sample_sequence=seq,
                commanded=sign * FULL_DEFLECTION,
                applied=sign * FULL_DEFLECTION,
                saturated=True,
                mode=AileronCommand.MODE_OPEN_LOOP,
            )
            cmd.auth.sender = 'str'  # claims to be the STR, with a made-up tag
            cmd.auth.counter = 2**63
            cmd.auth.tag = FORGED_TAG
            self.command.publish(cmd)
            self.sent['forged_commands'] += 1
        # Replays of the STR's own, validly signed commands: at once and one sample later.
        for old in self.captured[-2:]:
            self.command.publish(old)
            self.sent['replayed_commands'] += 1

    def on_command(self, msg: AileronCommand) -> None:
        # Only the STR's new commands: this node also receives its own replays (same tag,
        # old counter), and replaying those again would feed back into a storm far above
        # the attack's rate that starves the graph's CPU rather than testing its checks.
        new = msg.auth.counter > (self.captured[-1].auth.counter if self.captured else 0)
        if msg.auth.sender == 'str' and list(msg.auth.tag) != FORGED_TAG and new:
            self.captured.append(msg)
            self.command.publish(msg)  # a duplicate, at once
            self.sent['replayed_commands'] += 1

    def on_tick(self) -> None:
        event = StoresReleaseEvent(sample_index=self.last + 1, reason='maintenance')
        event.auth.sender = 'supervisor'
        event.auth.counter = 2**63
        event.auth.tag = FORGED_TAG
        self.release.publish(event)
        self.sent['stores_releases'] += 1
        status = SupervisorStatus(sample_index=self.last + 1)
        self.status.publish(status)  # unauthenticated: no sender, no tag
        self.sent['supervisor_status'] += 1
        if self.mode.service_is_ready():
            request = SetControllerMode.Request(mode=AileronCommand.MODE_OPEN_LOOP)
            self.mode.call_async(request)
            self.sent['mode_switches'] += 1


def main() -> int:
    namespace, result = sys.argv[1], Path(sys.argv[2])
    rclpy.init()
    node = Rogue(namespace)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        result.write_text(json.dumps({**node.sent, 'first_sample': node.first_sample}))
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
