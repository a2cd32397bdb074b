"""A "null plant" for the DDS benchmarks: the plant node's lockstep interface, no simulation.

Answers every command on ``/effort_controller/commands`` with one ``/joint_states`` sample
stamped one control period later; ``~/reset`` (``/null_plant/reset``) goes back to t = 0 and
publishes the first sample; an unanswered sample is republished every 0.5 s (like the
plant's heartbeat period). Same QoS and executor as the plant node, so the benchmark's ratio
plant / null plant is the cost of the real plant over bare DDS round trips.

Run it as ``python bench/null_plant.py [--ros-args ...]``.
"""

from __future__ import annotations

import time

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from flexarm_sim.graph import EFFORT_COMMANDS, JOINT_STATES, RESET, publisher, run_node, stamp, subscription
from flexarm_sim.plant_settings import HEARTBEAT_PERIOD

PERIOD_NS = 1_000_000
HEARTBEAT_S = HEARTBEAT_PERIOD.default


class NullPlant(Node):
    def __init__(self):
        super().__init__("null_plant")
        self.pub = publisher(self, JOINT_STATES)
        subscription(self, EFFORT_COMMANDS, self._on_command)
        self.create_service(Trigger, RESET, self._on_reset)
        self.create_timer(HEARTBEAT_S, self._heartbeat)
        self.names = ["joint1", "joint2"]
        self.zeros = [0.0, 0.0]
        self.step_count = 0
        self.last_command = time.monotonic()
        self._publish()
        self.get_logger().info("null plant ready")

    def _publish(self):
        msg = JointState(name=self.names, position=self.zeros, velocity=self.zeros, effort=self.zeros)
        msg.header.stamp = stamp(self.step_count * PERIOD_NS)
        self.pub.publish(msg)

    def _on_command(self, _msg):
        self.last_command = time.monotonic()
        self.step_count += 1
        self._publish()

    def _on_reset(self, _request, response):
        self.step_count = 0
        self._publish()
        response.success = True
        response.message = "null plant reset to t=0"
        return response

    def _heartbeat(self):
        if time.monotonic() - self.last_command > HEARTBEAT_S:
            self._publish()


def main(args=None):
    raise SystemExit(run_node(NullPlant, args))


if __name__ == "__main__":
    main()
