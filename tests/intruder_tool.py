"""An intruder that only appears: it creates a publisher on the aileron command topic.

Run as ``python intruder_tool.py NAMESPACE STAMP_FILE [NODE_NAME]`` on the run's domain (the
node is ``maintenance_tool`` unless named). Once the publisher exists it writes the
wall-clock time [s] to STAMP_FILE, publishes nothing, and waits for SIGINT. The supervisor's
intrusion watch must report it within a second.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException

from flutter_msgs.msg import AileronCommand
from flutter_node_common.graph import AILERON_COMMAND, qos_for


def main() -> int:
    namespace, stamp = sys.argv[1], Path(sys.argv[2])
    name = sys.argv[3] if len(sys.argv) > 3 else 'maintenance_tool'
    rclpy.init()
    node = rclpy.create_node(name, namespace=namespace)
    node.create_publisher(AileronCommand, AILERON_COMMAND.name, qos_for(AILERON_COMMAND))
    stamp.write_text(repr(time.time()))
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
