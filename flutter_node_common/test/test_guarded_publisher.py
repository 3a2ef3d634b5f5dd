"""A failed write on a real rclpy publisher is counted and returned, not raised."""

from __future__ import annotations

import rclpy
from rclpy.context import Context
from std_msgs.msg import Float64

from flutter_node_common.publishing import GuardedPublisher


def test_a_write_that_rcl_refuses_is_counted_and_the_caller_goes_on() -> None:
    context = Context()
    rclpy.init(context=context, domain_id=99)
    node = rclpy.create_node('guarded_publisher_test', context=context)
    guarded = GuardedPublisher(node.create_publisher(Float64, 'guarded', 10), node.get_logger())
    assert guarded.publish(Float64(data=1.0))
    assert guarded.failures == 0
    # After the context shut down, rcl refuses the write (RCLError): a real failed write.
    context.shutdown()
    assert not guarded.publish(Float64(data=2.0))
    assert not guarded.publish(Float64(data=3.0))
    assert guarded.failures == 2
    node.destroy_node()
