"""Controller node: SMC + observer (or tip tracking, open loop, computed torque) over ros2_control topics.

Takes ``joint_states`` and ``strain_gauges`` in a thread of its own as they arrive
(flexarm_sim.graph.TakingThread: a sample's joint states, then its strain, which the plant
publishes first; resets and parameter changes wait for the sample in hand); with the arm
file's ``sensors:`` section encoder and gauge readings, converted to the nominal model's coordinates by
flexarm_control.measurements.convert before the plausibility checks); for every state sample
(both topics with the same stamp, answered once) publishes the clamped torque
(a current I = τ/Ktg for an arm file with ``motor.command: current``) on ``effort_controller/commands``, the observer estimate on
``observer/estimate`` and ``controller/diagnostics``, and with tip tracking's payload
identification on, the estimate on ``controller/payload_estimate``. Samples stamped at or
after ``run_duration`` are not answered: in lockstep that ends a trial.

Refused, and logged per kind at most once a second with the count held back
(flexarm_sim.refusals): malformed samples, samples whose names or sizes are wrong or
whose values are implausible (flexarm_control.measurements), and samples stamped before the
last one answered in the trial. In lockstep, samples sent before the last reset (a previous
trial's, delivered late) are passed over silently (flexarm_sim.graph.LockstepGate). Settings
are checked by building their controller when they are set; that controller (its waypoints file read then) takes over at the
next reset, which builds nothing: a file deleted or changed afterwards does not
matter until ``trajectory.file`` is set again. With ``use_sim_time`` the node clock
follows the plant's ``clock``; the controller's work does not depend on it (trial
time is the stamp). Messages are taken and published as CDR bytes (flexarm_sim.cdr).
"""

from __future__ import annotations

import threading

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_srvs.srv import Trigger

from flexarm_sim.cdr import Float64MultiArrayCodec, JointStateCodec, JointStateDecoder
from flexarm_sim.graph import (CONTROLLER_DIAGNOSTICS, CONTROLLER_NODE, EFFORT_COMMANDS, JOINT_STATES,
                               OBSERVER_ESTIMATE, PAYLOAD_ESTIMATE, RESET, STRAIN_GAUGES, LockstepGate,
                               TakenSubscription, TakingThread, cdr_stamp_ns, declare_settings, publisher,
                               run_node, sender)
from flexarm_sim.refusals import RefusalLog, Refused
from flexarm_sim.sensors import gauge_names

from .measurements import Plausibility, conversion, convert, further_modes, restart, select
from .settings import SETTINGS, build_controller, with_defaults

#: rows of the diagnostics matrix (after data[0] = sample time)
DIAGNOSTIC_FIELDS = ("s", "q_ref", "qd_ref", "tau_raw", "tau", "saturated")
#: the values of a payload_estimate message after data[0] (the sample time)
PAYLOAD_ESTIMATE_FIELDS = ("m_hat", "std", "m_in_use", "samples")
#: how long (ns) a joint-states message waits for the strain message of its sample
STRAIN_WAIT_NS = 50_000_000
#: settings that rebuild the controller when changed (applied at the next reset)
_REBUILD_ON_RESET = {s.name for s in SETTINGS if not s.read_only}


def _prepared(controller):
    """The controller with its compiled per-sample code made ready where it has such
    (``prepare()``, e.g. ClosedLoopController.prepare): compiled before it answers a sample,
    not at a trial's first sample."""
    prepare = getattr(controller, "prepare", None)
    return controller if prepare is None else prepare()


class ControllerNode(Node):
    """The controller: answers each plant sample of a trial once with a torque command."""

    def __init__(self):
        super().__init__(CONTROLLER_NODE)
        self.values = with_defaults(declare_settings(self, SETTINGS))
        self.controller = _prepared(build_controller(self.values))
        self.pending = None  # the controller of settings changed since the last reset
        # torque per command unit: commands are torques, or currents I = τ/Ktg where the arm
        # file says motor.command: current (the plant converts back, flexarm_sim.simulator)
        self.command_gain = self.controller.arm.params.motor_limits().command_gain
        arm = self.controller.arm
        self.joint_names = arm.joint_names()
        self.mode_names = arm.mode_names()
        #: the arm file's sensors (read-only: the arm), converted to the model's coordinates
        self.conversion = conversion(arm, self.values["control_period"])
        if self.conversion.active:
            self.strain_names, self.further_modes = gauge_names(arm.params.sensors), _none
            self.measured = tuple(np.empty(k) for k in (arm.n_joints, arm.n_joints, arm.n_modes))
        else:
            self.strain_names, self.further_modes = self.mode_names, further_modes(arm.n_joints)
        self.plausibility = Plausibility(arm)
        self.refusals = RefusalLog(self.get_logger().warning)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # messages taken and published as CDR bytes (flexarm_sim.cdr), each of a fixed shape
        n, n_modes = arm.n_joints, arm.n_modes
        self.joints_decoder, self.strain_decoder = JointStateDecoder(), JointStateDecoder()  # the plant's shapes
        self.command_codec = Float64MultiArrayCodec(n)
        self.estimate_codec = JointStateCodec(self.mode_names, n_modes, n_modes)
        rows = len(DIAGNOSTIC_FIELDS)
        self.diagnostics_codec = Float64MultiArrayCodec(
            1 + rows * n, ((",".join(DIAGNOSTIC_FIELDS), rows, rows * n), (",".join(self.joint_names), n, n)),
            data_offset=1)  # data[0] is the sample time
        self.send_cmd = sender(publisher(self, EFFORT_COMMANDS))
        self.send_est = sender(publisher(self, OBSERVER_ESTIMATE))
        self.send_diag = sender(publisher(self, CONTROLLER_DIAGNOSTICS))
        self.payload_codec = Float64MultiArrayCodec(
            1 + len(PAYLOAD_ESTIMATE_FIELDS), ((",".join(PAYLOAD_ESTIMATE_FIELDS), len(PAYLOAD_ESTIMATE_FIELDS),
                                                len(PAYLOAD_ESTIMATE_FIELDS)),), data_offset=1)
        self.send_payload = sender(publisher(self, PAYLOAD_ESTIMATE))  # always offered: recorders match it
        self.strain = TakenSubscription(self, STRAIN_GAUGES)  # taken from after a sample's joint states
        self.create_service(Trigger, RESET, self._on_reset)
        self.latest_joints = self.latest_strain = self.latest_strain_ns = None
        self.gate = self._new_gate()
        self.lock = threading.Lock()  # held while a sample is answered, a reset or a parameter change applied
        self.taker = TakingThread(self, JOINT_STATES, self._on_joints, self.lock)
        self.get_logger().info(
            f"controller ready: {self.values['control_mode']} on a {arm.n_modes}-mode nominal model, "
            f"trajectory {self.values['trajectory.type']}, run_duration {self.values['run_duration']} s")

    # ------------------------------------------------------------ parameters
    def _on_set_parameters(self, params) -> SetParametersResult:
        changed = {p.name: p.value for p in params if p.name in self.values}  # not e.g. use_sim_time
        if not changed:
            return SetParametersResult(successful=True)
        candidate = dict(self.values, **changed)
        try:
            pending = _prepared(build_controller(candidate))
        except (ValueError, OSError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        with self.lock:
            self.values, self.pending = with_defaults(candidate), pending
            self.gate.from_zero = self._from_zero()  # applies to the trial waiting for its start
        if any(p.name in _REBUILD_ON_RESET for p in params):
            self.get_logger().info("controller settings changed: they take effect at the next reset")
        return SetParametersResult(successful=True)

    def _on_reset(self, _request, response):
        clock_s = self.get_clock().now().nanoseconds * 1e-9
        with self.lock:
            if self.pending is not None:
                self.controller, self.pending = self.pending, None
                self.conversion = conversion(self.controller.arm, self.values["control_period"])
                self.command_gain = self.controller.arm.params.motor_limits().command_gain
            self.controller.reset()
            restart(self.conversion)
            self.gate = self._new_gate()
            self.latest_joints = self.latest_strain = self.latest_strain_ns = None
        response.success = True
        response.message = (f"controller reset at node clock {clock_s:.3f} s: {self.values['control_mode']}, "
                            f"payload estimate {self.values['payload_estimate']} kg")
        return response

    # ------------------------------------------------------------ samples
    def _from_zero(self) -> bool:
        """A lockstep trial starts at stamp 0; a realtime one at the first sample after a reset."""
        return self.values["time_reference"] == "stamp"

    def _new_gate(self) -> LockstepGate:
        return LockstepGate(from_zero=self._from_zero())

    def _on_joints(self, msg: bytes, sent_ns: int):
        """A sensor_msgs/JointState of the joints, as CDR bytes, sent at ``sent_ns``."""
        if self.gate.sent_before(sent_ns):
            return  # a sample of before the reset, delivered late
        self.latest_joints = msg
        sample_ns = _stamp_or_none(msg)
        if sample_ns is not None:  # else malformed: _try_answer reports it
            self._take_strain(sample_ns)
        self._try_answer(sample_ns)

    def _take_strain(self, target: int):
        """Take strain messages in arrival order until one is stamped ``target`` (its
        sample's strain, published before the joint states, is normally there already; older
        ones and those sent before the reset are passed over). If none is and the latest is
        older, wait for it up to STRAIN_WAIT_NS once. (An unanswered lockstep sample is
        answered when the plant's heartbeat republishes it.)"""
        for waited in (False, True):
            if self.latest_strain_ns == target:
                return
            while (taken := self.strain.take()) is not None:
                data, sent_ns = taken
                if self.gate.sent_before(sent_ns):
                    continue
                self.latest_strain, self.latest_strain_ns = data, _stamp_or_none(data)
                if self.latest_strain_ns == target:
                    return
            latest = self.latest_strain_ns
            if waited or (latest is not None and latest > target):
                return  # stamps went back (a new trial), or this sample's strain was not kept
            self.strain.wait(STRAIN_WAIT_NS)

    def destroy_node(self):
        self.taker.stop()
        self.strain.destroy()
        super().destroy_node()

    def _try_answer(self, sample_ns: int | None):
        """Answer the latest joint states, stamped ``sample_ns`` (None: malformed), with the
        latest strain if that is of the same sample."""
        if self.latest_joints is None or self.latest_strain is None:
            return
        try:
            if sample_ns is None:
                cdr_stamp_ns(self.latest_joints)  # raises the reason it is malformed
            if self.latest_strain_ns is None:
                cdr_stamp_ns(self.latest_strain)
            if self.latest_strain_ns != sample_ns:
                return  # wait for the matching sample
            joints = self.joints_decoder.decode(self.latest_joints)
            strain = self.strain_decoder.decode(self.latest_strain)
        except ValueError as exc:
            self.refusals.report("malformed samples", f"sample not used: {exc}")
            return
        if self.gate.last_ns is not None and sample_ns < self.gate.last_ns:
            self.refusals.report("samples going back", f"sample stamped {sample_ns} ns not used: "
                                 f"the last answered one is stamped {self.gate.last_ns} ns")
            return
        t_ns = self.gate.offer(sample_ns)
        if t_ns is None:
            return  # a stale sample, or one answered already
        if t_ns * 1e-9 >= self.values["run_duration"] - 1e-12:
            return  # the trial is over
        try:
            q_r, qd_r = select(joints[1], joints[2], joints[3], self.joint_names, True)
            q_f, _ = select(strain[1], strain[2], strain[3], self.strain_names, False, self.further_modes)
            if self.conversion.active:
                convert(self.conversion, q_r, qd_r, q_f, *self.measured)
                q_r, qd_r, q_f = (a.copy() for a in self.measured)
            self.plausibility.check(q_r, qd_r, q_f)
        except Refused as exc:
            self.refusals.report(exc.kind, f"sample at t={t_ns * 1e-9:.6f} s (trial time) not used: {exc}")
            return
        self.gate.take(sample_ns)
        result = self.controller.step(t_ns * 1e-9, q_r, qd_r, q_f)
        self.send_cmd(self.command_codec.encode(result.tau / self.command_gain))
        self.send_est(self.estimate_codec.encode(sample_ns, result.q_f_hat, result.qd_f_hat))
        rows = (result.s, result.q_ref, result.qd_ref, result.tau_raw, result.tau,
                np.asarray(result.saturated, dtype=float))
        self.send_diag(self.diagnostics_codec.encode([t_ns * 1e-9] + np.concatenate(rows).tolist()))
        estimate = getattr(self.controller, "payload_estimate", None)
        if estimate is not None:
            self.send_payload(self.payload_codec.encode([t_ns * 1e-9, *estimate]))


def _stamp_or_none(data: bytes):
    """The leading stamp (ns) of a CDR message, None for a malformed one."""
    try:
        return cdr_stamp_ns(data)
    except ValueError:
        return None


def _none(_name) -> bool:
    """No further strain names (a sensor map names its gauges exactly)."""
    return False


def main(args=None):
    raise SystemExit(run_node(ControllerNode, args))


if __name__ == "__main__":
    main()
