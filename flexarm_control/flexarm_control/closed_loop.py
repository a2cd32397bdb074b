"""The closed-loop trial runner: plant + controller + recording, one record format.

:func:`run_closed_loop` advances the plant (``flexarm_sim.kernels.rk4_step``, what
``Simulator.step`` integrates with) one control period at a time under the
controller's torque and records every sample. A :class:`ClosedLoopController` runs
as one compiled call of its own :func:`flexarm_control.law.control_step` (the
controller node's per-sample law), a :class:`~flexarm_control.tip_tracking.TipTrackingController`
likewise with :func:`~flexarm_control.tip_tracking.tip_tracking_step` (with payload
identification :func:`~flexarm_control.tip_tracking.identified_step`, the record then has
``payload_estimate``: m̂, σ_m, payload in use after each sample); an :class:`OpenLoopController` as one compiled call
over its torque table; any other controller (ComputedTorqueController, subclasses)
through its Python ``step`` inside the same loop skeleton with the compiled plant
step. numba compiles with fastmath off (no reassociation, no FMA contraction), so
the records equal the stepwise Python loop (Simulator.step + controller.step, what
the ROS graph does) bit for bit; tests/stepwise_loop.py keeps that loop as the test
oracle. :func:`run_closed_loop_batch` runs several payload trials concurrently
(threads; the compiled trials release the GIL).

Record (one row per sample k, t_k = k dt): t, q, qd (plant state at t_k), tau
(applied over [t_k, t_k+1)), tau_raw, s, saturated, qd_f_hat, q_f_hat, tip
(flexible tip), tip_ref (rigid FK of the reference), tip_error.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple, Optional, Sequence

import numpy as np
from numba import njit

from flexarm_sim import FlexibleArm, jit_cache, kernels
from flexarm_sim import sensors
from flexarm_sim.simulator import DEFAULT_SUBSTEPS, SimulationError, Simulator

from . import law, measurements, nominal, observer, tip_tracking
from .controllers import ClosedLoopController, OpenLoopController
from .tip_tracking import TipTrackingController
from .law import mode_selection

__all__ = ["run_closed_loop", "run_closed_loop_batch", "is_compiled", "PlantData", "TrialRecord"]

_OK, _BAD_COMMAND, _BAD_STATE = kernels.STEP_OK, kernels.STEP_BAD_COMMAND, kernels.STEP_BAD_STATE


class PlantData(NamedTuple):
    """The plant as the trial kernels see it."""
    km: kernels.KernelModel
    m_p: float               # payload mass
    i_p: float               # payload rotary inertia
    dt: float                # control period
    substeps: int            # RK4 steps per period
    nj: int                  # joints (the motors are km.motor, limited inside the integrator)


class TrialRecord(NamedTuple):
    """The recorded arrays filled by the trial kernels (one row per sample)."""
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    tau_raw: np.ndarray
    s: np.ndarray
    saturated: np.ndarray
    q_f_hat: np.ndarray
    qd_f_hat: np.ndarray
    tip: np.ndarray


# ------------------------------------------------------------ compiled pieces
class Sensing(NamedTuple):
    """What the controller is given at a sample: the plant's sensor readings, converted to the
    controller's coordinates (``active``), or the plant's coordinates selected by ``sel``."""
    active: bool
    sensors: sensors.SensorData          # the plant's sensor map
    conv: measurements.ConversionData    # the controller's conversion
    sel: np.ndarray                      # ideal sensors: plant q_f indices the controller sees
    pos: np.ndarray                      # scratch: encoder angles, hub rates, gauge readings
    vel: np.ndarray
    strain: np.ndarray
    q_r: np.ndarray                      # out: what the controller's step is given
    qd_r: np.ndarray
    q_f: np.ndarray


@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def _measure(sg, x):
    """sg.q_r, sg.qd_r, sg.q_f ← what the controller node would take from the plant at state x:
    the readings (``sensors.read_sensors``) converted (``measurements.convert``), the same
    compiled functions as the plant and controller nodes; ideal sensors: the coordinates."""
    n = x.shape[0] // 2
    nj = sg.q_r.shape[0]
    if sg.active:
        sensors.read_sensors(sg.sensors, x[:n], x[n:], sg.pos, sg.vel, sg.strain)
        measurements.convert(sg.conv, sg.pos, sg.vel, sg.strain, sg.q_r, sg.qd_r, sg.q_f)
        return
    for i in range(nj):
        sg.q_r[i] = x[i]
        sg.qd_r[i] = x[n + i]
    for j in range(sg.sel.shape[0]):
        sg.q_f[j] = x[nj + sg.sel[j]]


class TrialWorkspace(NamedTuple):
    """The work arrays of a trial, allocated once by the trial kernel: the per-sample code
    allocates nothing (it is compiled without numba's runtime, ``jit_cache.NO_RUNTIME``)."""
    y: np.ndarray            # (2 n_dof,) the state being integrated
    applied: np.ndarray      # (nj,) the clamped torque
    command: np.ndarray      # (nj,) the command as the graph's controller publishes it (torque or current)
    u: np.ndarray            # (nj,) the open-loop controller's clamped torque
    saturated: np.ndarray    # (nj,) bool: where it is clamped
    no_s: np.ndarray         # (nj,) zeros: s of a controller without a sliding surface
    no_modes: np.ndarray     # (nf,) zeros: modal estimates of a controller without an observer


@njit(cache=True, nogil=True)
def _trial_workspace(n, nj, nf):
    return TrialWorkspace(np.empty(2 * n), np.empty(nj), np.empty(nj), np.empty(nj),
                          np.empty(nj, np.bool_), np.zeros(nj), np.zeros(nf))


@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def _plant_step(plant, x, u, ws, rec, k):
    """``Simulator.step`` after sample k (:func:`kernels.step_period` of the command the
    controller node would publish for torque u); x ← the new state, rec.tau[k] ← the applied
    torque. Returns step_period's status."""
    command, km = ws.command, plant.km
    for i in range(u.shape[0]):  # the controller node's conversion: I = τ/Ktg for a current-commanded arm
        command[i] = u[i] / km.motor.command_gain[i]
    status = kernels.step_period(x, command, plant.dt, plant.substeps, km, plant.m_p, plant.i_p, ws.y, ws.applied)
    if status == _OK:
        for i in range(x.shape[0]):
            x[i] = ws.y[i]
        for i in range(u.shape[0]):
            rec.tau[k, i] = ws.applied[i]
    return status


@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def _record_sample(k, x, plant, rec, u, u_raw, s, saturated, x1, x2):
    """Row k of the record: plant state and tip at t_k, the controller's output and estimates."""
    n = x.shape[0] // 2
    Q, QD, TAU, TAU_RAW, S, SAT, QFH, QDFH = (rec.q, rec.qd, rec.tau, rec.tau_raw, rec.s,
                                              rec.saturated, rec.q_f_hat, rec.qd_f_hat)
    for i in range(n):
        Q[k, i] = x[i]
        QD[k, i] = x[n + i]
    kernels.tip_position(x[:n], plant.km, rec.tip[k])
    for i in range(u.shape[0]):
        TAU_RAW[k, i] = u_raw[i]
        S[k, i] = s[i]
        SAT[k, i] = saturated[i]
        TAU[k, i] = u[i]      # the applied torque replaces it after the plant step
    for j in range(x1.shape[0]):
        QFH[k, j] = x1[j]
        QDFH[k, j] = x2[j]


# One sample of each trial kernel (measure → control → record → plant step; no plant step
# after the last sample) and its loop, which allocates the sample's work arrays once.
@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def _smc_sample(plant, x, k, nsteps, control, state, law_ws, ref, sg, rec, ws):
    _measure(sg, x)
    law.control_step(control, state, law_ws, sg.q_r, sg.qd_r, sg.q_f, ref, min(k, ref.q.shape[0] - 1))
    _record_sample(k, x, plant, rec, state.u, state.u_raw, state.s, state.saturated,
                   state.x1, state.x2)
    return _plant_step(plant, x, state.u, ws, rec, k) if k < nsteps else _OK


@njit(cache=True, nogil=True)
def _smc_trial(plant, x, nsteps, control, state, ref, sg, rec):
    """The closed loop with :func:`law.control_step` for samples 0..nsteps; returns (status, k).
    ref: the controller's reference grid (``SampledReference.grid``: sample k uses row k, the
    last row from there on, as ``SampledReference.row``)."""
    nj, nf = ref.q.shape[1], rec.q_f_hat.shape[1]
    ws = _trial_workspace(x.shape[0] // 2, nj, nf)
    law_ws = nominal.nominal_workspace(nj, sg.q_f.shape[0])
    for k in range(nsteps + 1):
        status = _smc_sample(plant, x, k, nsteps, control, state, law_ws, ref, sg, rec, ws)
        if status != _OK:
            return status, k
    return _OK, nsteps


@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def _tip_tracking_sample(plant, x, k, nsteps, control, state, ref, sg, rec, ws):
    _measure(sg, x)
    tip_tracking.tip_tracking_step(control, state, sg.q_r, sg.qd_r, ref, k)
    _record_sample(k, x, plant, rec, state.u, state.u_raw, ws.no_s, state.saturated,
                   ws.no_modes, ws.no_modes)
    return _plant_step(plant, x, state.u, ws, rec, k) if k < nsteps else _OK


@njit(cache=True, nogil=True)
def _tip_tracking_trial(plant, x, nsteps, control, state, ref, sg, rec):
    """The closed loop with :func:`tip_tracking.tip_tracking_step`; returns (status, k)."""
    ws = _trial_workspace(x.shape[0] // 2, ref.q.shape[1], rec.q_f_hat.shape[1])
    for k in range(nsteps + 1):
        status = _tip_tracking_sample(plant, x, k, nsteps, control, state, ref, sg, rec, ws)
        if status != _OK:
            return status, k
    return _OK, nsteps


@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def _open_loop_sample(plant, x, k, nsteps, utab, limits, sg, rec, ws):
    _measure(sg, x)
    kernels.clamp_torques(utab[k], sg.qd_r, limits, ws.u, ws.saturated)
    _record_sample(k, x, plant, rec, ws.u, utab[k], ws.no_s, ws.saturated, ws.no_modes, ws.no_modes)
    return _plant_step(plant, x, ws.u, ws, rec, k) if k < nsteps else _OK


@njit(cache=True, nogil=True)
def _open_loop_trial(plant, x, nsteps, utab, limits, sg, rec):
    """The loop for a torque table (one row per sample) clamped at the measured q̇_r."""
    ws = _trial_workspace(x.shape[0] // 2, utab.shape[1], rec.q_f_hat.shape[1])
    for k in range(nsteps + 1):
        status = _open_loop_sample(plant, x, k, nsteps, utab, limits, sg, rec, ws)
        if status != _OK:
            return status, k
    return _OK, nsteps


@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def _identified_sample(plant, x, k, nsteps, control, state, ident, tables, sg, rec, est, ws):
    law_, istate = ident
    _measure(sg, x)
    tip_tracking.identified_step(control, law_, istate, state, sg.q_r, sg.qd_r, sg.q_f, tables, k)
    for j in range(3):
        est[k, j] = istate.out[j]
    _record_sample(k, x, plant, rec, state.u, state.u_raw, ws.no_s, state.saturated,
                   ws.no_modes, ws.no_modes)
    return _plant_step(plant, x, state.u, ws, rec, k) if k < nsteps else _OK


@njit(cache=True, nogil=True)
def _identified_trial(plant, x, nsteps, control, state, ident, tables, sg, rec, est):
    """The closed loop with :func:`tip_tracking.identified_step` (what the controller is given:
    ``sg``); est[k] ← (m̂, σ_m, payload in use) after sample k; returns (status, k)."""
    ws = _trial_workspace(x.shape[0] // 2, state.u.shape[0], rec.q_f_hat.shape[1])
    for k in range(nsteps + 1):
        status = _identified_sample(plant, x, k, nsteps, control, state, ident, tables, sg, rec, est, ws)
        if status != _OK:
            return status, k
    return _OK, nsteps


jit_cache.refresh_on_change(__name__, depends_on=(kernels, nominal, observer, law, tip_tracking, sensors,
                                                  measurements))


def is_compiled(controller) -> bool:
    """True if :func:`run_closed_loop` runs this controller as one compiled call."""
    return type(controller) in (ClosedLoopController, OpenLoopController, TipTrackingController)


# ------------------------------------------------------------------- driver
def _selection(plant_arm: FlexibleArm, controller) -> np.ndarray:
    """Plant q_f indices the controller sees (plant → controller modes, then the
    controller's own ``measured_selection``)."""
    idx = np.arange(plant_arm.n_modes, dtype=np.int64)
    own = controller.measured_selection
    if own is None and plant_arm.modes_per_link != controller.arm.modes_per_link:
        idx = idx[mode_selection(plant_arm.modes_per_link, controller.arm.modes_per_link)]
    if own is not None and idx.shape[0] != controller.arm.n_modes:
        idx = idx[own]
    if idx.shape[0] != controller.arm.n_modes:
        raise ValueError(f"plant modes {plant_arm.modes_per_link} do not give the controller's "
                         f"{controller.arm.modes_per_link}")
    return np.ascontiguousarray(idx)


def _sensing(plant_arm: FlexibleArm, controller, dt: float) -> Sensing:
    """What the controller is given (:class:`Sensing`): the plant's sensor readings converted by
    the controller (an arm file with ``sensors:``), or the plant's coordinates (ideal sensors).
    ValueError when the plant's sensors are not the ones the controller's arm file names."""
    smap = sensors.SensorMap(plant_arm)
    nominal_arm = controller.arm
    if (plant_arm.params.sensors is None) != (nominal_arm.params.sensors is None) or (
            not smap.ideal and smap.strain_names != sensors.gauge_names(nominal_arm.params.sensors)):
        raise ValueError("the plant's sensors (its arm file's sensors: section) are not the controller's")
    nj = plant_arm.n_joints
    uses_modes = isinstance(controller, ClosedLoopController) or getattr(controller, "identification", None) is not None
    if not smap.ideal:
        sel = np.zeros(0, np.int64)  # the conversion gives the controller's modes
    elif uses_modes:
        sel = _selection(plant_arm, controller)
    else:
        sel = np.arange(plant_arm.n_modes, dtype=np.int64)
    conv = measurements.conversion(nominal_arm, dt)
    nf = sel.shape[0] if smap.ideal else nominal_arm.n_modes
    return Sensing(not smap.ideal, smap.data, conv, sel, np.empty(nj), np.empty(nj), np.empty(smap.n_strain),
                   np.empty(nj), np.empty(nj), np.empty(nf))


def _raise(status, k, u):
    if status == _BAD_COMMAND:
        raise ValueError(f"torque command contains NaN or inf: {np.asarray(u).tolist()}")
    raise SimulationError(f"non-finite state after step {k}; "
                          "reduce the control period or raise substeps")


def _run_python_controller(plant, x, nsteps, controller, sg, rec):
    """The loop skeleton of the compiled trials with ``controller.step`` in Python."""
    ws = _trial_workspace(x.shape[0] // 2, plant.nj, rec.q_f_hat.shape[1])
    for k in range(nsteps + 1):
        _measure(sg, x)
        r = controller.step(k * plant.dt, sg.q_r.copy(), sg.qd_r.copy(), sg.q_f.copy())
        u = np.ascontiguousarray(r.tau, dtype=float)
        _record_sample(k, x, plant, rec, u, *(np.ascontiguousarray(a) for a in r[1:4]),
                       np.ascontiguousarray(r.q_f_hat, dtype=float),
                       np.ascontiguousarray(r.qd_f_hat, dtype=float))
        status = _plant_step(plant, x, u, ws, rec, k) if k < nsteps else _OK
        if status != _OK:
            return status, k
    return _OK, nsteps


def run_closed_loop(plant_arm: FlexibleArm, controller, duration, control_period=1e-3,
                    substeps=DEFAULT_SUBSTEPS, q0=None) -> dict:
    """One closed-loop trial: sample the plant → controller → plant step, deterministic.

    ``controller.dt`` must equal ``control_period``; q0: initial joint angles (default
    the reference at t = 0), modes at rest. q_f reaches the controller in its own mode
    layout. Returns the record dict (module doc). Errors: ValueError for a non-finite
    command, SimulationError for a non-finite state. The controller is left in the
    state its own stepping would leave it in.
    """
    dt = float(control_period)
    if hasattr(controller, "dt") and abs(controller.dt - dt) > 1e-15:
        raise ValueError(f"controller period {controller.dt} != control_period {dt}")
    sim = Simulator(plant_arm, dt, substeps=substeps)
    traj = controller.trajectory
    sim.reset(np.asarray(traj.sample(0.0)[0], float) if q0 is None else q0)
    nj, n = plant_arm.n_joints, plant_arm.n_dof
    if controller.arm.n_joints != nj:
        raise ValueError(f"controller has {controller.arm.n_joints} joints, plant {nj}")
    controller.reset()
    nsteps = int(round(duration / dt))
    t = np.arange(nsteps + 1) * dt
    nfc, rows = controller.arm.n_modes, nsteps + 1
    rec = TrialRecord(np.empty((rows, n)), np.empty((rows, n)), np.empty((rows, nj)),
                      np.empty((rows, nj)), np.empty((rows, nj)), np.empty((rows, nj), bool),
                      np.empty((rows, nfc)), np.empty((rows, nfc)), np.empty((rows, 2)))
    plant = PlantData(plant_arm.kernel_model, float(plant_arm.payload_mass),
                      float(plant_arm.payload_inertia), dt, int(sim.substeps),
                      nj)
    x = np.ascontiguousarray(sim.state, dtype=float).copy()
    kind = type(controller)
    est = None
    sg = _sensing(plant_arm, controller, dt)
    if kind is ClosedLoopController:
        status, k = _smc_trial(plant, x, nsteps, controller.law, controller.state,
                               controller.reference.grid, sg, rec)
    elif kind is TipTrackingController and controller.identification is not None:
        idn = controller.identification
        est = np.full((rows, 3), np.nan)
        status, k = _identified_trial(plant, x, nsteps, controller.law, controller.state,
                                      (idn.law, idn.state), idn.tables, sg, rec, est)
    elif kind is TipTrackingController:
        status, k = _tip_tracking_trial(plant, x, nsteps, controller.law, controller.state,
                                        controller.grid, sg, rec)
    elif kind is OpenLoopController:
        status, k = _open_loop_trial(plant, x, nsteps, controller.torque_table(t),
                                     controller.limits, sg, rec)
    else:
        status, k = _run_python_controller(plant, x, nsteps, controller, sg, rec)
    if status != _OK:
        _raise(status, k, rec.tau[k])
    out = {"t": t, "q": rec.q, "qd": rec.qd, "tau": rec.tau, "tau_raw": rec.tau_raw, "s": rec.s,
           "saturated": rec.saturated, "qd_f_hat": rec.qd_f_hat, "q_f_hat": rec.q_f_hat,
           "tip": rec.tip}
    if est is not None:
        out["payload_estimate"] = est  # m̂, σ_m, payload in use after each sample
    out["tip_ref"] = traj.tip_path(t, [lp.length for lp in plant_arm.params.links])
    out["tip_error"] = np.linalg.norm(out["tip"] - out["tip_ref"], axis=1)
    return out


def run_closed_loop_batch(plant_arm: FlexibleArm, payloads: Optional[Sequence[float]] = None,
                          duration=None, control_period=1e-3, substeps=DEFAULT_SUBSTEPS, q0=None, *,
                          controllers=None, controller_payload="follow", settings=None,
                          workers: Optional[int] = None, errors="raise") -> list:
    """Several closed-loop trials at once; a list of :func:`run_closed_loop` dicts.

    Trial i is ``run_closed_loop(plant_i, controller_i, duration, ...)``, bit for bit.
    ``payloads``: plant payload masses m_i (plant i = ``plant_arm.with_payload(m_i,
    plant_arm.payload_inertia)``); None: every trial uses ``plant_arm`` as is.
    ``controllers``: one controller per trial (distinct objects), or None to
    build them with :func:`flexarm_control.settings.build_controller` from
    ``settings`` (a dict) with ``payload_estimate`` = m_i
    (``controller_payload="follow"``) or the given number for all trials.
    ``duration``: default the settings' ``run_duration`` (required with
    ``controllers``). ``workers``: threads (default: CPU count); the compiled
    trials run in parallel (they release the GIL). ``errors="return"`` puts
    the exception object in the list instead of raising the first one.
    """
    if payloads is None and controllers is None:
        raise ValueError("give payloads, controllers, or both")
    if errors not in ("raise", "return"):
        raise ValueError(f"errors must be 'raise' or 'return', got {errors!r}")
    if controllers is None:
        from .settings import build_controller, with_defaults
        base = dict(settings or {})
        base.setdefault("control_period", float(control_period))
        controllers = []
        for m in payloads:
            est = float(m) if controller_payload == "follow" else float(controller_payload)
            controllers.append(build_controller(dict(base, payload_estimate=est)))
        if duration is None:
            duration = with_defaults(base)["run_duration"]
    controllers = list(controllers)
    if payloads is None:
        plants = [plant_arm] * len(controllers)
    else:
        plants = [plant_arm.with_payload(float(m), plant_arm.payload_inertia) for m in payloads]
    if len(plants) != len(controllers):
        raise ValueError(f"{len(plants)} payloads but {len(controllers)} controllers")
    if len({id(c) for c in controllers}) != len(controllers):
        raise ValueError("every trial needs its own controller object")
    if duration is None:
        raise ValueError("duration is required with controllers")

    def one(i):
        try:
            return run_closed_loop(plants[i], controllers[i], duration, control_period,
                                   substeps, q0)
        except (ValueError, ArithmeticError, SimulationError) as exc:
            if errors == "return":
                return exc
            raise

    n_workers = max(1, min(len(plants), workers or os.cpu_count() or 1))
    if n_workers == 1:
        return [one(i) for i in range(len(plants))]
    with ThreadPoolExecutor(max_workers=n_workers) as pool:
        return list(pool.map(one, range(len(plants))))
