"""Plant node: the simulated flexible arm behind ros2_control-style topics.

Publishes ``joint_states`` (effort = applied torque), ``strain_gauges``
(modal amplitudes; with the arm file's ``sensors:`` section the encoders' hub angles and
rates and the gauges' readings instead, flexarm_sim.sensors), ``tip_position``, with the
``ground_truth`` setting the true state on ``plant/ground_truth`` and, in lockstep,
``clock`` (first: a sample's topics in the order of graph.PLANT_TOPIC_ORDER, the
controller's inputs right after the clock, what only recorders take last); takes torques on
``effort_controller/commands`` in a thread of its own as they arrive (graph.TakingThread; the
timers, resets and parameter changes wait for the command in hand). Lockstep: every accepted
command advances the simulation by one control period and publishes the next sample; a command
sent before the last reset (a previous trial's, delivered late) is passed over silently
(graph.LockstepGate.sent_before); realtime: a
timer steps at the control rate, holding the last command, and a watchdog
applies zero torque when commands stop.

The heartbeat, watchdog and realtime timers, and the time of the last command
they compare with, run on the steady clock (times read with ``time.monotonic_ns``, the
CLOCK_MONOTONIC that rcl's steady clock reads, without building rclpy Time objects), never
on the node's clock: with
``use_sim_time`` that clock only advances with the plant's own ``clock``, i.e.
with commands. Refused commands (malformed ones too) are logged per kind of fault
at most once a second, with the count held back (flexarm_sim.refusals).
Messages are taken and published as CDR bytes (flexarm_sim.cdr): the same messages,
without building message objects.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RclClock
from rclpy.clock import ClockType
from rclpy.node import Node
from std_srvs.srv import Trigger

from .cdr import Float64MultiArrayCodec, JointStateCodec, PointStampedCodec, encode_clock
from .graph import (CLOCK, COMMAND_QUEUE, EFFORT_COMMANDS, GROUND_TRUTH, JOINT_STATES, PLANT_NODE,
                    PLANT_TOPIC_ORDER, RESET, STRAIN_GAUGES, TIP_POSITION, LockstepGate, TakingThread,
                    declare_settings, publisher, run_node, sender)
from .model import FlexibleArm
from .params import ArmParams, ParameterError
from .plant_settings import APPLIED_AT_RESET, ARM, PLANT_SETTINGS, validate_plant_settings
from .refusals import RefusalLog, Refused
from .sensors import SensorMap
from .simulator import SimulationError, Simulator, validate_command


class PlantNode(Node):
    """The plant: the arm simulated one control period per command (lockstep) or in real time."""

    def __init__(self):
        super().__init__(PLANT_NODE)
        arm = declare_settings(self, (ARM,))[ARM.name]  # first: other defaults depend on it
        self.params = ArmParams.from_yaml(arm)
        self.base_arm = FlexibleArm(self.params)
        values = validate_plant_settings(declare_settings(self, PLANT_SETTINGS, self.params), self.params)
        self.mode = values["mode"]
        self.period_ns = int(round(values["control_period"] * 1e9))
        self._sim_settings = dict(substeps=values["substeps"], integrator=values["integrator"])
        self.joint_names = self.base_arm.joint_names()
        self.mode_names = self.base_arm.mode_names()
        self.sensor_map = SensorMap(self.base_arm)
        n, n_dof = self.base_arm.n_joints, self.base_arm.n_dof
        # messages published and taken as CDR bytes (flexarm_sim.cdr), each of a fixed shape
        self.codecs = {JOINT_STATES.name: JointStateCodec(self.joint_names, n, n, n),
                       STRAIN_GAUGES.name: JointStateCodec(self.sensor_map.strain_names, self.sensor_map.n_strain),
                       TIP_POSITION.name: PointStampedCodec("base"),
                       EFFORT_COMMANDS.name: Float64MultiArrayCodec(n),
                       GROUND_TRUTH.name: JointStateCodec(self.joint_names + self.mode_names, n_dof, n_dof)}

        # the sample's senders (ground truth always offered, so that recorders match it; published
        # only with the ground_truth setting; clock only in lockstep)
        self.send = {t.name: sender(publisher(self, t))
                     for t in PLANT_TOPIC_ORDER if t is not CLOCK or self.mode == "lockstep"}
        self.ground_truth = values["ground_truth"]
        self.steady = RclClock(clock_type=ClockType.STEADY_TIME)
        self.refusals = RefusalLog(self.get_logger().warning)
        self.create_service(Trigger, RESET, self._on_reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.command = np.zeros(self.base_arm.n_joints)
        self.last_command_ns = None
        self.watchdog_tripped = False
        self.trial = LockstepGate(from_zero=self.mode == "lockstep")  # reset with the simulation
        self.lock = threading.Lock()  # held while a command, a timer or a reset changes the simulation
        self.reset()
        if self.mode == "lockstep":
            # republish an unanswered sample so a controller that starts late still gets it
            self.create_timer(values["heartbeat_period"], self._heartbeat, clock=self.steady)
        else:
            self.create_timer(self.period_ns * 1e-9, self._realtime_tick, clock=self.steady)
        self.taker = TakingThread(self, EFFORT_COMMANDS, self._on_command, self.lock, COMMAND_QUEUE)
        self.get_logger().info(
            f"plant ready: arm {self.params.name!r} ({self.base_arm.n_joints} joints, "
            f"{self.base_arm.n_modes} modes), {self.mode} at {1e9 / self.period_ns:.0f} Hz, "
            f"payload {self.sim.arm.payload_mass} kg")

    def _on_set_parameters(self, params) -> SetParametersResult:
        candidate = {s.name: self.get_parameter(s.name).value for s in PLANT_SETTINGS}
        candidate.update({p.name: p.value for p in params if p.name in candidate})
        try:
            validate_plant_settings(candidate, self.params)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        changed = [p.name for p in params if p.name in APPLIED_AT_RESET]
        if changed:
            self.get_logger().info(f"{', '.join(changed)} changed: takes effect at the next reset")
        return SetParametersResult(successful=True)

    # ----------------------------------------------------------- simulation
    def reset(self):
        """Apply pending parameters and return to the initial state at t = 0."""
        get = lambda name: self.get_parameter(name).value  # noqa: E731
        arm = self.base_arm.with_payload(get("payload_mass"), get("payload_inertia"))
        self.sim = Simulator(arm, self.period_ns * 1e-9, **self._sim_settings).prepare()
        self.sim.reset(get("initial_joint_positions"), get("initial_joint_velocities"))
        self.rng = np.random.default_rng(get("noise_seed"))
        self.noise = (get("position_noise_std"), get("velocity_noise_std"), get("strain_noise_std"))
        self.command[:] = 0.0
        self.trial.reset()
        self._publish_sample()

    def _on_reset(self, _request, response):
        with self.lock:
            self.reset()
        response.success = True
        response.message = (f"reset to t=0 with payload {self.sim.arm.payload_mass} kg, "
                            f"inertia {self.sim.arm.payload_inertia} kg m^2")
        self.get_logger().info(response.message)
        return response

    def destroy_node(self):
        self.taker.stop()
        super().destroy_node()

    def _on_command(self, msg: bytes, sent_ns: int):
        """A std_msgs/Float64MultiArray command, as CDR bytes, sent at ``sent_ns``."""
        if self.trial.sent_before(sent_ns):
            return  # a command of before the reset, delivered late
        try:
            data = self.codecs[EFFORT_COMMANDS.name].decode(msg)
        except ValueError as exc:
            self.refusals.report("malformed commands", f"command rejected: {exc}")
            return
        if data and all(math.isnan(v) for v in data):
            return  # forward_command_controller convention: an all-NaN command is ignored
        try:
            tau = validate_command(data, self.sim.arm.n_joints)
        except Refused as exc:
            self.refusals.report(exc.kind, f"command rejected: {exc}")
            return
        self.command = tau
        self.last_command_ns = time.monotonic_ns()
        if self.mode == "lockstep":
            self._advance()

    def _advance(self):
        try:
            self.sim.step(self.command)
        except SimulationError as exc:
            self.get_logger().error(f"{exc}; state kept, send a reset")
            return
        self._publish_sample()

    def _heartbeat(self):
        now = time.monotonic_ns()
        quiet_ns = self.get_parameter("heartbeat_period").value * 1e9
        with self.lock:
            if self.last_command_ns is None or now - self.last_command_ns > quiet_ns:
                self._publish_sample()

    def _realtime_tick(self):
        now = time.monotonic_ns()
        timeout_ns = self.get_parameter("watchdog_timeout").value * 1e9
        with self.lock:
            stale = self.last_command_ns is None or now - self.last_command_ns > timeout_ns
            if stale and not self.watchdog_tripped:
                self.get_logger().warning("watchdog: no command within the timeout, applying zero torque")
            self.watchdog_tripped = stale
            if stale:
                self.command = np.zeros(self.sim.arm.n_joints)
            self._advance()

    # ------------------------------------------------------------ messages
    def _publish_sample(self):
        """Publish the current sample, one stamp, in the order of PLANT_TOPIC_ORDER: the clock,
        the controller's inputs, then the tip and ground truth (computed after those went out)."""
        sim, arm = self.sim, self.sim.arm
        if self.mode == "lockstep":
            t_ns = sim.step_count * self.period_ns
        else:
            t_ns = self.get_clock().now().nanoseconds
        n = arm.n_joints
        q, qd = sim.q, sim.qd
        if self.sensor_map.ideal:
            measured_q, measured_qd, measured_f = q[:n], qd[:n], q[n:]
        else:
            measured_q, measured_qd, measured_f = self.sensor_map.read(q, qd)
        pos_std, vel_std, strain_std = self.noise
        if pos_std or vel_std or strain_std:
            measured_q = measured_q + pos_std * self.rng.standard_normal(n)
            measured_qd = measured_qd + vel_std * self.rng.standard_normal(n)
            measured_f = measured_f + strain_std * self.rng.standard_normal(measured_f.shape[0])
        codecs, send = self.codecs, self.send
        if self.mode == "lockstep":
            send[CLOCK.name](encode_clock(t_ns))
        send[STRAIN_GAUGES.name](codecs[STRAIN_GAUGES.name].encode(t_ns, measured_f))
        send[JOINT_STATES.name](codecs[JOINT_STATES.name].encode(t_ns, measured_q, measured_qd,
                                                                        sim.applied_torque))
        tip = sim.tip_position
        send[TIP_POSITION.name](codecs[TIP_POSITION.name].encode(t_ns, float(tip[0]), float(tip[1])))
        if self.ground_truth:
            send[GROUND_TRUTH.name](codecs[GROUND_TRUTH.name].encode(t_ns, q, qd))


#: the order _publish_sample writes, which must be the contract's
assert PLANT_TOPIC_ORDER == (CLOCK, STRAIN_GAUGES, JOINT_STATES, TIP_POSITION, GROUND_TRUTH)


def main(args=None):
    raise SystemExit(run_node(PlantNode, args))


if __name__ == "__main__":
    main()
