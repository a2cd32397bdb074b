"""The stepwise Python closed loop: the test oracle and bench baseline of the trial runner.

Per sample exactly what the ROS graph does: the plant's ``Simulator.step`` and the
controller's ``step``, one control period at a time. ``flexarm_control.closed_loop.
run_closed_loop`` must return the same record, bit for bit (tests/test_closed_loop.py).
"""

from __future__ import annotations

import numpy as np

from flexarm_sim import FlexibleArm, kernels
from flexarm_sim.kinematics import planar_fk
from flexarm_sim.simulator import DEFAULT_SUBSTEPS, Simulator
from flexarm_control.controllers import ClosedLoopController
from flexarm_control.law import mode_selection


def simulate_closed_loop(plant_arm: FlexibleArm, controller, duration, control_period=1e-3,
                         substeps=DEFAULT_SUBSTEPS, q0=None, strain_noise=None) -> dict:
    """sample the plant → controller.step → plant.step(τ); the record of run_closed_loop
    (controller.dt = control_period is the caller's business here). ``strain_noise``: an
    optional function k ↦ noise added to the measured modal amplitudes the controller gets
    (the plant node's strain_noise_std, here outside the compiled runner)."""
    traj, dt = controller.trajectory, float(control_period)
    sim = Simulator(plant_arm, dt, substeps=substeps)
    sim.reset(np.asarray(traj.sample(0.0)[0], float) if q0 is None else q0)
    sel = None  # plant modes → controller modes, unless the controller selects them itself
    measures = isinstance(controller, ClosedLoopController) or getattr(controller, "identification", None) is not None
    if measures and controller.measured_selection is None \
            and plant_arm.modes_per_link != controller.arm.modes_per_link:
        sel = mode_selection(plant_arm.modes_per_link, controller.arm.modes_per_link)
    controller.reset()
    nsteps = int(round(duration / dt))
    nj, n = plant_arm.n_joints, plant_arm.n_dof
    rec = {"t": np.arange(nsteps + 1) * dt, "q": np.empty((nsteps + 1, n)),
           "qd": np.empty((nsteps + 1, n)), "tau": np.empty((nsteps + 1, nj)),
           "tau_raw": np.empty((nsteps + 1, nj)), "s": np.empty((nsteps + 1, nj)),
           "saturated": np.empty((nsteps + 1, nj), bool)}
    qd_f_hat, q_f_hat, estimates = [], [], []
    for k in range(nsteps + 1):
        q, qd = sim.q, sim.qd
        rec["q"][k], rec["qd"][k] = q, qd
        q_f = q[nj:] if sel is None else q[nj:][sel]
        if strain_noise is not None:
            q_f = q_f + strain_noise(k)
        r = controller.step(k * dt, q[:nj], qd[:nj], q_f)
        rec["tau_raw"][k], rec["s"][k], rec["saturated"][k] = r.tau_raw, r.s, r.saturated
        qd_f_hat.append(r.qd_f_hat)
        if getattr(controller, "identification", None) is not None:
            estimates.append(controller.payload_estimate[:3])
        q_f_hat.append(r.q_f_hat)
        rec["tau"][k] = sim.step(r.tau) if k < nsteps else r.tau
    if getattr(controller, "identification", None) is not None:
        rec["payload_estimate"] = np.array(estimates)
    rec["qd_f_hat"] = np.array(qd_f_hat)
    rec["q_f_hat"] = np.array(q_f_hat)
    M, h, out3 = np.empty((n, n)), np.empty(n), np.empty(3)
    rec["tip"] = np.empty((nsteps + 1, 2))
    for k in range(nsteps + 1):
        kernels.mass_bias(rec["q"][k], rec["qd"][k], plant_arm.kernel_model,
                          plant_arm.payload_mass, plant_arm.payload_inertia, M, h, out3)
        rec["tip"][k] = out3[:2]
    rec["tip_ref"] = planar_fk(traj.sample(rec["t"])[0], [lp.length for lp in plant_arm.params.links])
    rec["tip_error"] = np.linalg.norm(rec["tip"] - rec["tip_ref"], axis=1)
    return rec
