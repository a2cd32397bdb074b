"""Compiled closed loop: a whole trial (plant + controller + recording) in one numba call.

:func:`run_closed_loop` returns what :func:`flexarm_control.smc.simulate_closed_loop`
returns (same keys, shapes, dtypes and values, bit for bit) for a
:class:`~flexarm_control.smc.ClosedLoopController` or an
:class:`~flexarm_control.smc.OpenLoopController`; any other controller is run by
``simulate_closed_loop`` itself. :func:`run_closed_loop_batch` runs several
payload trials concurrently (one thread per core; the compiled trial releases
the GIL).

Where the time went (MLCC Table 1 arm: plant 2 + 2 modes, controller 1 + 1,
3 s at 1 kHz, 8 RK4 substeps; 2-core AMD EPYC, shared): ``simulate_closed_loop``
takes 0.23 s (13x real time). cProfile: 47 % in the compiled ``kernels.rk4``
(44 µs a period: 32 forward-dynamics evaluations of 1.4 µs, a third of it the
allocation of 15 small work arrays and calls with dozens of array arguments),
~45 % Python around it (``Simulator.step`` validation/clamp/finite check ≈ 10 µs,
``ClosedLoopController.step`` ≈ 10 µs of which 4 µs in ``_closed_loop_step``,
the tip pass, recording) and the rest in the controller kernel.
``run_closed_loop``: 54 ms (55x; 18 µs a period = RK4 15.5 µs — 32 × 0.49 µs:
mass-matrix points ≈ 0.3, Cholesky ≈ 0.13, sin/cos ≈ 0.015 — controller 1.9 µs,
the rest 0.7 µs). What is left is the arithmetic itself: halving ``substeps``
halves the time (4 substeps: ≈ 92x, tip within 2e-7 m of 16 substeps).

Here the loop is one compiled function. The plant integrator is the plant's own:
``flexarm_sim.kernels.rk4_ws`` (what ``Simulator.step`` / ``Simulator.run`` call;
allocation-free, lower-triangle M, see ``kernels._dynamics``) with one workspace
per trial, and the recorded tip is ``kernels.tip_position``. This module holds no
dynamics.

The controller is ``smc._closed_loop_step`` itself (no copy), called with the
same arguments as ``ClosedLoopController.step`` passes it. numba compiles with
fastmath off (no reassociation, no FMA contraction), so the results equal the
Python loop's bit for bit (tests/test_fastloop.py checks every recorded array
with ``np.array_equal``).
"""

from __future__ import annotations

import hashlib
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Optional, Sequence

import numpy as np
from numba import njit

from flexarm_sim import FlexibleArm, kernels
from flexarm_sim.simulator import DEFAULT_SUBSTEPS, SimulationError, Simulator

from . import smc
from .smc import ClosedLoopController, OpenLoopController, mode_selection, simulate_closed_loop

__all__ = ["run_closed_loop", "run_closed_loop_batch", "is_compiled"]

_OK, _BAD_COMMAND, _BAD_STATE = 0, 1, 2


# ------------------------------------------------------------ plant step
# The plant's integrator is flexarm_sim.kernels.rk4_ws (the one Simulator.step /
# Simulator.run use): allocation-free, so it is called here with one workspace.


@njit(cache=True, nogil=True)
def _plant_step(x, y, u, applied, dt, substeps, km, m_p, i_p, stall, no_load, ws):
    """``Simulator.step``: finite command → envelope clamp → RK4 → finite state; x ← new state."""
    n = x.shape[0] // 2
    nj = u.shape[0]
    for i in range(nj):
        if not np.isfinite(u[i]):
            return _BAD_COMMAND
    for i in range(nj):  # flexarm_sim.motor.clamp_torque: np.minimum(np.maximum(τ, lo), hi)
        k1 = stall[i]
        k2 = k1 / no_load[i]
        lo = -k1 - k2 * x[n + i]
        hi = k1 - k2 * x[n + i]
        v = u[i]
        if not v >= lo:
            v = lo
        if not v <= hi:
            v = hi
        applied[i] = v
    for i in range(2 * n):
        y[i] = x[i]
    kernels.rk4_ws(y, applied, dt, substeps, km, m_p, i_p, ws)
    for i in range(2 * n):
        if not np.isfinite(y[i]):
            return _BAD_STATE
    for i in range(2 * n):
        x[i] = y[i]
    return _OK


@njit(cache=True, nogil=True)
def _record_state(k, x, km, Q, QD, TIP, tip2):
    n = x.shape[0] // 2
    for i in range(n):
        Q[k, i] = x[i]
        QD[k, i] = x[n + i]
    kernels.tip_position(x[:n], km, tip2)
    TIP[k, 0] = tip2[0]
    TIP[k, 1] = tip2[1]


# ------------------------------------------------------------- trial kernels
@njit(cache=True, nogil=True)
def _smc_trial(x, nsteps, dt, substeps, km, m_p, i_p, stall, no_load, sel,
               ckm, m_lo, m_hi, ci_p, use_range, QR, QDR, QDDR, FF, FFON, lam, lamp, K, phi, swi,
               vary_phi, phi0, k_phi, cdt, obs_on, xh1, xh2, fhat, gains, cstall, cnl,
               Q, QD, TAU, TAURAW, S, SAT, QFH, QDFH, TIP, last_u):
    """The loop of ``simulate_closed_loop`` for a ClosedLoopController; returns (status, k)."""
    n = x.shape[0] // 2
    nj = QR.shape[1]
    nfc = sel.shape[0]
    ws = kernels.workspace(n)
    y = np.empty(2 * n)
    tip2 = np.empty(2)
    q_r = np.empty(nj)
    qd_r = np.empty(nj)
    q_f = np.empty(nfc)
    u_raw = np.empty(nj)
    u = np.empty(nj)
    sat = np.empty(nj, np.bool_)
    s = np.empty(nj)
    applied = np.empty(nj)
    for k in range(nsteps + 1):
        _record_state(k, x, km, Q, QD, TIP, tip2)
        for i in range(nj):
            q_r[i] = x[i]
            qd_r[i] = x[n + i]
        for j in range(nfc):
            q_f[j] = x[nj + sel[j]]
        smc._closed_loop_step(ckm, m_lo, m_hi, ci_p, use_range, q_r, qd_r, q_f,
                              QR[k], QDR[k], QDDR[k], FF[k], FFON[k], lam, lamp, K, phi, swi,
                              vary_phi, phi0, k_phi, cdt, obs_on, k == 0,
                              xh1, xh2, fhat, gains, cstall, cnl, u_raw, u, sat, s)
        for i in range(nj):
            TAURAW[k, i] = u_raw[i]
            S[k, i] = s[i]
            SAT[k, i] = sat[i]
            last_u[i] = u[i]
        for j in range(nfc):
            QFH[k, j] = xh1[j]
            QDFH[k, j] = xh2[j]
        if k < nsteps:
            status = _plant_step(x, y, u, applied, dt, substeps, km, m_p, i_p, stall,
                                 no_load, ws)
            if status != _OK:
                return status, k
            for i in range(nj):
                TAU[k, i] = applied[i]
        else:
            for i in range(nj):
                TAU[k, i] = u[i]
    return _OK, nsteps


@njit(cache=True, nogil=True)
def _open_loop_trial(x, nsteps, dt, substeps, km, m_p, i_p, stall, no_load,
                     UTAB, cstall, cnl, Q, QD, TAU, TAURAW, SAT, TIP, last_u):
    """The loop of ``simulate_closed_loop`` for an OpenLoopController (UTAB: τ per sample)."""
    n = x.shape[0] // 2
    nj = UTAB.shape[1]
    ws = kernels.workspace(n)
    y = np.empty(2 * n)
    tip2 = np.empty(2)
    u = np.empty(nj)
    sat = np.empty(nj, np.bool_)
    applied = np.empty(nj)
    for k in range(nsteps + 1):
        _record_state(k, x, km, Q, QD, TIP, tip2)
        smc._motor_clamp(UTAB[k], x[n:n + nj], cstall, cnl, u, sat)
        for i in range(nj):
            TAURAW[k, i] = UTAB[k, i]
            SAT[k, i] = sat[i]
            last_u[i] = u[i]
        if k < nsteps:
            status = _plant_step(x, y, u, applied, dt, substeps, km, m_p, i_p, stall,
                                 no_load, ws)
            if status != _OK:
                return status, k
            for i in range(nj):
                TAU[k, i] = applied[i]
        else:
            for i in range(nj):
                TAU[k, i] = u[i]
    return _OK, nsteps


_JITTED = (_plant_step, _record_state, _smc_trial, _open_loop_trial)


def _guard_cache() -> None:
    """Drop this module's numba cache when a module it compiles in has changed.

    numba's cache is keyed on this file only; the trial kernels embed
    ``smc._closed_loop_step`` and ``kernels.rk4_ws``, so an edit there must
    invalidate them too (a stamp of those sources is kept beside the cache).
    """
    try:
        h = hashlib.sha1()
        for mod in (smc, kernels):
            with open(mod.__file__, "rb") as f:
                h.update(f.read())
        digest = h.hexdigest()
        cache_dir = _smc_trial._cache._cache_path
        stamp = os.path.join(cache_dir, "fastloop.deps-stamp")
        try:
            with open(stamp) as f:
                if f.read().strip() == digest:
                    return
        except OSError:
            pass
        for d in _JITTED:
            d._cache.flush()
        with open(stamp, "w") as f:
            f.write(digest)
    except Exception:  # pragma: no cover - caching is an optimisation only
        pass


_guard_cache()


def is_compiled(controller) -> bool:
    """True if :func:`run_closed_loop` runs this controller compiled (else the Python loop)."""
    return type(controller) in (ClosedLoopController, OpenLoopController)


# ------------------------------------------------------------------- driver
def _grid_reference(controller, t):
    """controller.reference(t_k) and .feedforward(t_k) for every sample, as
    ClosedLoopController.step sees them: q, q̇, q̈ references, τ_ff and its on flag."""
    ref = controller.reference
    nj = controller.arm.n_joints
    if type(ref) is smc._Reference:
        kk = np.round(t / ref.dt).astype(np.int64)
        ok = (kk >= 0) & (kk < ref.q.shape[0])
        kk_c = np.where(ok, kk, 0)
        ok &= np.abs(t - kk_c * ref.dt) <= 1e-9 * np.maximum(1.0, np.abs(t))
        out = [np.ascontiguousarray(a[kk_c], dtype=float) for a in (ref.q, ref.qd, ref.qdd, ref.ff)]
        on = np.ascontiguousarray(ref.ff_on[kk_c])
        rest = np.nonzero(~ok)[0]
    else:
        out = [np.empty((t.size, nj)) for _ in range(4)]
        on = np.empty(t.size, np.bool_)
        rest = np.arange(t.size)
    for k in rest:
        tk = float(t[k])
        tau_ff, on[k] = ref.feedforward(tk)
        for dst, val in zip(out, (*ref(tk), tau_ff)):
            dst[k] = val
    return (*out, on)


def _prepare(plant_arm: FlexibleArm, controller, duration, control_period, substeps, q0):
    dt = float(control_period)
    if hasattr(controller, "dt") and abs(controller.dt - dt) > 1e-15:
        raise ValueError(f"controller period {controller.dt} != control_period {dt}")
    sim = Simulator(plant_arm, dt, substeps=substeps)
    traj = controller.trajectory
    if q0 is None:
        q0 = np.asarray(traj.sample(0.0)[0], float)
    sim.reset(q0)
    controller.reset()
    nsteps = int(round(duration / dt))
    nj, n = plant_arm.n_joints, plant_arm.n_dof
    if controller.arm.n_joints != nj:
        raise ValueError(f"controller has {controller.arm.n_joints} joints, plant {nj}")
    rec = {"t": np.arange(nsteps + 1) * dt, "q": np.empty((nsteps + 1, n)),
           "qd": np.empty((nsteps + 1, n)), "tau": np.empty((nsteps + 1, nj)),
           "tau_raw": np.empty((nsteps + 1, nj)), "s": np.empty((nsteps + 1, nj)),
           "saturated": np.empty((nsteps + 1, nj), bool)}
    plant = (np.ascontiguousarray(sim.state, dtype=float).copy(), nsteps, dt, int(sim.substeps),
             plant_arm.kernel_model, float(plant_arm.payload_mass), float(plant_arm.payload_inertia),
             np.array(plant_arm.params.stall_torques(), float),
             np.array(plant_arm.params.no_load_speeds(), float))
    return dt, nsteps, rec, plant


def _selection(plant_arm, controller) -> np.ndarray:
    """Plant q_f indices the controller sees (simulate_closed_loop + ClosedLoopController.step)."""
    idx = np.arange(plant_arm.n_modes, dtype=np.int64)
    if controller._sel is None and plant_arm.modes_per_link != controller.arm.modes_per_link:
        idx = idx[mode_selection(plant_arm.modes_per_link, controller.arm.modes_per_link)]
    if controller._sel is not None and idx.shape[0] != controller.arm.n_modes:
        idx = idx[controller._sel]
    if idx.shape[0] != controller.arm.n_modes:
        raise ValueError(f"plant modes {plant_arm.modes_per_link} do not give the controller's "
                         f"{controller.arm.modes_per_link}")
    return np.ascontiguousarray(idx)


def _raise(status, k, u):
    if status == _BAD_COMMAND:
        raise ValueError(f"torque command contains NaN or inf: {np.asarray(u).tolist()}")
    raise SimulationError(f"non-finite state after step {k}; "
                          "reduce the control period or raise substeps")


def _finish(rec, plant_arm, traj):
    lengths = [lp.length for lp in plant_arm.params.links]
    qref = traj.sample(rec["t"])[0]
    th = np.cumsum(qref, axis=1)
    rec["tip_ref"] = np.stack([np.cos(th) @ lengths, np.sin(th) @ lengths], axis=1)
    rec["tip_error"] = np.linalg.norm(rec["tip"] - rec["tip_ref"], axis=1)
    return rec


def _run_smc(plant_arm, c: ClosedLoopController, duration, control_period, substeps, q0):
    sel = _selection(plant_arm, c)
    dt, nsteps, rec, plant = _prepare(plant_arm, c, duration, control_period, substeps, q0)
    nj, nfc = plant_arm.n_joints, c.arm.n_modes
    QR, QDR, QDDR, FF, FFON = _grid_reference(c, rec["t"])
    m, o, s = c.smc.model, c.observer, c.smc
    qfh, qdfh = np.empty((nsteps + 1, nfc)), np.empty((nsteps + 1, nfc))
    tip = np.empty((nsteps + 1, 2))
    last_u = np.zeros(nj)
    status, k = _smc_trial(*plant, sel, m.km, m.m_lo, m.m_hi, m.i_p, m.use_range,
                           QR, QDR, QDDR, FF, FFON, s.lam, s.lambda_prime, s.K, s.phi, c._swi,
                           s.varying_phi, s.phi0, s.k_phi, c.dt, c.observer_on,
                           o.x1, o.x2, o.fhat, o.gains, c._stall, c._no_load,
                           rec["q"], rec["qd"], rec["tau"], rec["tau_raw"], rec["s"],
                           rec["saturated"], qfh, qdfh, tip, last_u)
    c._first = False
    c.last_tau = last_u
    if status != _OK:
        _raise(status, k, last_u)
    rec["qd_f_hat"], rec["q_f_hat"], rec["tip"] = qdfh, qfh, tip
    return _finish(rec, plant_arm, c.trajectory)


def _run_open_loop(plant_arm, c: OpenLoopController, duration, control_period, substeps, q0):
    dt, nsteps, rec, plant = _prepare(plant_arm, c, duration, control_period, substeps, q0)
    nj, nfc = plant_arm.n_joints, c.arm.n_modes
    t = rec["t"]
    idx = np.floor(t / c.dt + 1e-9).astype(np.int64)      # OpenLoopController.torque
    idx = np.clip(idx, 0, c.tau.shape[0] - 1)             # OpenLoopController.torque_at
    utab = np.ascontiguousarray(c.tau[idx], dtype=float)
    stall = np.asarray(c.arm.params.stall_torques(), float)
    nl = np.asarray(c.arm.params.no_load_speeds(), float)
    tip = np.empty((nsteps + 1, 2))
    last_u = np.zeros(nj)
    status, k = _open_loop_trial(*plant, utab, stall, nl, rec["q"], rec["qd"], rec["tau"],
                                 rec["tau_raw"], rec["saturated"], tip, last_u)
    if status != _OK:
        _raise(status, k, last_u)
    rec["s"][:] = 0.0
    rec["qd_f_hat"] = np.zeros((nsteps + 1, nfc))
    rec["q_f_hat"] = np.zeros((nsteps + 1, nfc))
    rec["tip"] = tip
    return _finish(rec, plant_arm, c.trajectory)


def run_closed_loop(plant_arm: FlexibleArm, controller, duration, control_period=1e-3,
                    substeps=DEFAULT_SUBSTEPS, q0=None) -> dict:
    """:func:`smc.simulate_closed_loop`, compiled: same arguments, same dict, same bits.

    ClosedLoopController and OpenLoopController run as one numba call; any
    other controller (ComputedTorqueController, subclasses) runs in
    ``simulate_closed_loop``. Errors are those of the Python loop
    (ValueError for a non-finite command, SimulationError for a non-finite state).
    The controller is left in the state the Python loop leaves it in.
    """
    kind = type(controller)
    if kind is ClosedLoopController:
        return _run_smc(plant_arm, controller, duration, control_period, substeps, q0)
    if kind is OpenLoopController:
        return _run_open_loop(plant_arm, controller, duration, control_period, substeps, q0)
    return simulate_closed_loop(plant_arm, controller, duration, control_period, substeps, q0)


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
