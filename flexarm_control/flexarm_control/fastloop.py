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
takes 0.23 s (13x real time). cProfile: 47 % in the compiled ``_kernels.rk4``
(44 µs a period: 32 forward-dynamics evaluations of 1.4 µs, a third of it the
allocation of 15 small work arrays and calls with dozens of array arguments),
~45 % Python around it (``Simulator.step`` validation/clamp/finite check ≈ 10 µs,
``ClosedLoopController.step`` ≈ 10 µs of which 4 µs in ``_closed_loop_step``,
the tip pass, recording) and the rest in the controller kernel.
``run_closed_loop``: 54 ms (55x; 18 µs a period = RK4 15.5 µs — 32 × 0.49 µs:
mass-matrix points ≈ 0.3, Cholesky ≈ 0.13, sin/cos ≈ 0.015 — controller 1.9 µs,
the rest 0.7 µs). What is left is the arithmetic itself: halving ``substeps``
halves the time (4 substeps: ≈ 92x, tip within 2e-7 m of 16 substeps).

Here the loop is one compiled function, and the plant integrator is an exact,
allocation-free replica of ``_kernels.rk4``: the same floating-point operations
in the same order, minus work whose result is not used or is exactly zero:

* only the lower triangle of M is formed (the Cholesky solve of
  ``_kernels._solve_spd`` reads nothing else);
* the potential energy is not accumulated;
* a point on link i only touches the columns of q that can move it (the angle
  rows and modes of links ≤ i): the skipped Jacobian entries are ±0, so their
  products add ±0 to sums that start at +0 and are unchanged by it (finite
  values; a sum started at +0 never becomes −0 under round-to-nearest);
* gravity points are skipped when gravity is zero (they subtract w·(J·0) = ±0);
* the tip position is computed from the tip chain only (it depends on no
  Jacobian).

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
from typing import NamedTuple, Optional, Sequence

import numpy as np
from numba import njit

from flexarm_sim import FlexibleArm, _kernels
from flexarm_sim.simulator import DEFAULT_SUBSTEPS, SimulationError, Simulator

from . import smc
from .smc import ClosedLoopController, OpenLoopController, mode_selection, simulate_closed_loop

__all__ = ["run_closed_loop", "run_closed_loop_batch", "is_compiled", "PlantModel", "plant_model"]

_OK, _BAD_COMMAND, _BAD_STATE = 0, 1, 2


# ------------------------------------------------------------ plant kernels
class PlantModel(NamedTuple):
    """The plant's KernelModel re-laid for the integrator below (one point list per link)."""
    angle: np.ndarray        # (L, n)
    link_off: np.ndarray     # (L,)
    link_nm: np.ndarray      # (L,)
    cols: np.ndarray         # (L,): points of link i only move q[:cols[i]]
    pt_start: np.ndarray     # (L+1,): link i's points are pt_start[i]:pt_start[i+1]
    pt_zeta: np.ndarray      # (P, Z): inertia points, then gravity points, then the tip
    pt_w: np.ndarray         # (P,)
    pt_kind: np.ndarray      # (P,): 0 inertia point, 1 gravity point, 2 link tip
    rot_omega: np.ndarray
    rot_inertia: np.ndarray
    payload_omega: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    gravity: np.ndarray


def plant_columns(km: _kernels.KernelModel, n_dof: int) -> np.ndarray:
    """Per link i: 1 + the last column of q that can move a point of links ≤ i."""
    n_links = km.link_off.shape[0]
    cols = np.empty(n_links, dtype=np.int64)
    m = 0
    for i in range(n_links):
        nz = np.nonzero(km.angle[i])[0]
        if nz.size:
            m = max(m, int(nz[-1]) + 1)
        if km.link_nm[i] > 0:
            m = max(m, int(km.link_off[i] + km.link_nm[i]))
        cols[i] = min(m, n_dof)
    if n_links:
        cols[-1] = n_dof  # the payload uses the last tip's full Jacobian
    return cols


def plant_model(km: _kernels.KernelModel, n_dof: int) -> PlantModel:
    """:class:`PlantModel` of a KernelModel (gravity points dropped when gravity is 0:
    they would subtract w·(J·0) = ±0 from h)."""
    with_gravity = bool(np.any(km.gravity != 0.0))
    starts, zetas, ws, kinds = [0], [], [], []
    for i in range(km.link_off.shape[0]):
        for p in range(km.pt_start[i], km.pt_start[i + 1]):
            zetas.append(km.pt_zeta[p]); ws.append(km.pt_w[p]); kinds.append(0)
        if with_gravity:
            for p in range(km.gp_start[i], km.gp_start[i + 1]):
                zetas.append(km.gp_zeta[p]); ws.append(km.gp_w[p]); kinds.append(1)
        zetas.append(km.tip_zeta[i]); ws.append(0.0); kinds.append(2)
        starts.append(len(kinds))
    c = np.ascontiguousarray
    return PlantModel(c(km.angle, dtype=float), c(km.link_off, dtype=np.int64),
                      c(km.link_nm, dtype=np.int64), plant_columns(km, n_dof),
                      np.array(starts, dtype=np.int64),
                      c(np.array(zetas, dtype=float).reshape(len(kinds), km.tip_zeta.shape[1])),
                      np.array(ws, dtype=float), np.array(kinds, dtype=np.int64),
                      c(km.rot_omega, dtype=float), c(km.rot_inertia, dtype=float),
                      c(km.payload_omega, dtype=float), c(km.stiffness, dtype=float),
                      c(km.damping, dtype=float), c(km.gravity, dtype=float))


@njit(cache=True, nogil=True)
def _rk4_ws(y, tau, dt, substeps, pm, m_p, i_p, ws):
    """``_kernels.rk4`` advancing y in place: the same floating-point operations in the
    same order (``accel`` → ``mass_bias`` lower triangle → ``_solve_spd``, all inlined
    by hand, so that no call with dozens of array arguments sits in the inner loop)."""
    M, h, O, JO, aO, J, a, r, kk, q, qd, v2, v3 = ws
    n = y.shape[0] // 2
    nt = tau.shape[0]
    n_links = pm.link_off.shape[0]
    angle = pm.angle
    hs = dt / substeps
    for _ in range(substeps):
        for i in range(n):
            q[i] = y[i]
            qd[i] = y[n + i]
        for st in range(4):
            # ---- _kernels.mass_bias (M lower triangle and h only)
            for i in range(n):
                h[i] = 0.0
                for k in range(i + 1):
                    M[i, k] = 0.0
                JO[0, i] = 0.0
                JO[1, i] = 0.0
            O[0] = 0.0
            O[1] = 0.0
            aO[0] = 0.0
            aO[1] = 0.0
            nc = n
            for li in range(n_links):
                th = 0.0
                om = 0.0
                for k in range(n):
                    th += angle[li, k] * q[k]
                    om += angle[li, k] * qd[k]
                c = np.cos(th)
                s = np.sin(th)
                off = pm.link_off[li]
                nm = pm.link_nm[li]
                nc = pm.cols[li]
                for p in range(pm.pt_start[li], pm.pt_start[li + 1]):
                    # -- _kernels._point on the columns < nc
                    zeta = pm.pt_zeta[p]
                    px = zeta[1]
                    py = 0.0
                    vy = 0.0
                    for j in range(nm):
                        py += q[off + j] * zeta[2 + j]
                        vy += qd[off + j] * zeta[2 + j]
                    z0 = zeta[0]
                    rpx = c * px - s * py
                    rpy = s * px + c * py
                    r[0] = z0 * O[0] + rpx
                    r[1] = z0 * O[1] + rpy
                    for k in range(nc):
                        J[0, k] = z0 * JO[0, k] - rpy * angle[li, k]
                        J[1, k] = z0 * JO[1, k] + rpx * angle[li, k]
                    for j in range(nm):
                        J[0, off + j] += -s * zeta[2 + j]
                        J[1, off + j] += c * zeta[2 + j]
                    a[0] = z0 * aO[0] - om * om * rpx - 2.0 * om * c * vy
                    a[1] = z0 * aO[1] - om * om * rpy - 2.0 * om * s * vy
                    kind = pm.pt_kind[p]
                    if kind == 0:
                        # -- _kernels._accumulate, lower triangle
                        w = pm.pt_w[p]
                        for i in range(nc):
                            ji0 = w * J[0, i]
                            ji1 = w * J[1, i]
                            h[i] += ji0 * a[0] + ji1 * a[1]
                            for k in range(i + 1):
                                M[i, k] += ji0 * J[0, k] + ji1 * J[1, k]
                    elif kind == 1:
                        w = pm.pt_w[p]
                        for k in range(nc):
                            h[k] -= w * (J[0, k] * pm.gravity[0] + J[1, k] * pm.gravity[1])
                    else:
                        O[0] = r[0]
                        O[1] = r[1]
                        for k in range(nc):
                            JO[0, k] = J[0, k]
                            JO[1, k] = J[1, k]
                        aO[0] = a[0]
                        aO[1] = a[1]
            if m_p > 0.0:
                for i in range(nc):
                    ji0 = m_p * J[0, i]
                    ji1 = m_p * J[1, i]
                    h[i] += ji0 * a[0] + ji1 * a[1]
                    for k in range(i + 1):
                        M[i, k] += ji0 * J[0, k] + ji1 * J[1, k]
                for k in range(nc):
                    h[k] -= m_p * (J[0, k] * pm.gravity[0] + J[1, k] * pm.gravity[1])
            for ri in range(pm.rot_inertia.shape[0]):
                for i in range(n):
                    for k in range(i + 1):
                        M[i, k] += pm.rot_inertia[ri] * pm.rot_omega[ri, i] * pm.rot_omega[ri, k]
            if i_p > 0.0:
                for i in range(n):
                    for k in range(i + 1):
                        M[i, k] += i_p * pm.payload_omega[i] * pm.payload_omega[k]
            for i in range(n):
                acc = 0.0
                for k in range(n):
                    acc += pm.stiffness[i, k] * q[k] + pm.damping[i, k] * qd[k]
                h[i] += acc
            # ---- _kernels.accel: b = τ − h, then _kernels._solve_spd(M, b, kk[st])
            for i in range(n):
                h[i] = -h[i]
            for i in range(nt):
                h[i] += tau[i]
            for j in range(n):
                d = M[j, j]
                for k in range(j):
                    d -= M[j, k] * M[j, k]
                d = np.sqrt(d)
                M[j, j] = d
                for i in range(j + 1, n):
                    v = M[i, j]
                    for k in range(j):
                        v -= M[i, k] * M[j, k]
                    M[i, j] = v / d
            for i in range(n):
                v = h[i]
                for k in range(i):
                    v -= M[i, k] * kk[st, k]
                kk[st, i] = v / M[i, i]
            for i in range(n - 1, -1, -1):
                v = kk[st, i]
                for k in range(i + 1, n):
                    v -= M[k, i] * kk[st, k]
                kk[st, i] = v / M[i, i]
            # ---- the RK4 stage update of _kernels.rk4
            if st == 0:
                for i in range(n):
                    q[i] = y[i] + 0.5 * hs * y[n + i]
                    qd[i] = y[n + i] + 0.5 * hs * kk[0, i]
            elif st == 1:
                for i in range(n):
                    v2[i] = qd[i]
                for i in range(n):
                    q[i] = y[i] + 0.5 * hs * v2[i]
                    qd[i] = y[n + i] + 0.5 * hs * kk[1, i]
            elif st == 2:
                for i in range(n):
                    v3[i] = qd[i]
                for i in range(n):
                    q[i] = y[i] + hs * v3[i]
                    qd[i] = y[n + i] + hs * kk[2, i]
            else:
                for i in range(n):
                    v1 = y[n + i]
                    y[i] += hs / 6.0 * (v1 + 2.0 * v2[i] + 2.0 * v3[i] + qd[i])
                    y[n + i] += hs / 6.0 * (kk[0, i] + 2.0 * kk[1, i] + 2.0 * kk[2, i] + kk[3, i])


@njit(cache=True, nogil=True)
def _tip(q, pm, out):
    """out[0:2] = the tip position of ``_kernels.mass_bias`` (the tip chain only)."""
    n = q.shape[0]
    o0 = 0.0
    o1 = 0.0
    r0 = 0.0
    r1 = 0.0
    for li in range(pm.link_off.shape[0]):
        th = 0.0
        for k in range(n):
            th += pm.angle[li, k] * q[k]
        c = np.cos(th)
        s = np.sin(th)
        off = pm.link_off[li]
        zeta = pm.pt_zeta[pm.pt_start[li + 1] - 1]
        px = zeta[1]
        py = 0.0
        for j in range(pm.link_nm[li]):
            py += q[off + j] * zeta[2 + j]
        z0 = zeta[0]
        rpx = c * px - s * py
        rpy = s * px + c * py
        r0 = z0 * o0 + rpx
        r1 = z0 * o1 + rpy
        o0 = r0
        o1 = r1
    out[0] = r0
    out[1] = r1


@njit(cache=True, nogil=True)
def _workspace(n):
    return (np.empty((n, n)), np.empty(n), np.empty(2), np.empty((2, n)), np.empty(2),
            np.empty((2, n)), np.empty(2), np.empty(2), np.empty((4, n)), np.empty(n),
            np.empty(n), np.empty(n), np.empty(n))


@njit(cache=True, nogil=True)
def _plant_step(x, y, u, applied, dt, substeps, pmod, m_p, i_p, stall, no_load, ws):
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
    _rk4_ws(y, applied, dt, substeps, pmod, m_p, i_p, ws)
    for i in range(2 * n):
        if not np.isfinite(y[i]):
            return _BAD_STATE
    for i in range(2 * n):
        x[i] = y[i]
    return _OK


@njit(cache=True, nogil=True)
def _record_state(k, x, pmod, Q, QD, TIP, tip2):
    n = x.shape[0] // 2
    for i in range(n):
        Q[k, i] = x[i]
        QD[k, i] = x[n + i]
    _tip(x[:n], pmod, tip2)
    TIP[k, 0] = tip2[0]
    TIP[k, 1] = tip2[1]


# ------------------------------------------------------------- trial kernels
@njit(cache=True, nogil=True)
def _smc_trial(x, nsteps, dt, substeps, pmod, m_p, i_p, stall, no_load, sel,
               ckm, m_lo, m_hi, ci_p, use_range, QR, QDR, QDDR, lam, lamp, K, phi, swi,
               vary_phi, phi0, k_phi, cdt, obs_on, xh1, xh2, fhat, gains, cstall, cnl,
               Q, QD, TAU, TAURAW, S, SAT, QFH, QDFH, TIP, last_u):
    """The loop of ``simulate_closed_loop`` for a ClosedLoopController; returns (status, k)."""
    n = x.shape[0] // 2
    nj = QR.shape[1]
    nfc = sel.shape[0]
    ws = _workspace(n)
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
        _record_state(k, x, pmod, Q, QD, TIP, tip2)
        for i in range(nj):
            q_r[i] = x[i]
            qd_r[i] = x[n + i]
        for j in range(nfc):
            q_f[j] = x[nj + sel[j]]
        smc._closed_loop_step(ckm, m_lo, m_hi, ci_p, use_range, q_r, qd_r, q_f,
                              QR[k], QDR[k], QDDR[k], lam, lamp, K, phi, swi,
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
            status = _plant_step(x, y, u, applied, dt, substeps, pmod, m_p, i_p, stall,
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
def _open_loop_trial(x, nsteps, dt, substeps, pmod, m_p, i_p, stall, no_load,
                     UTAB, cstall, cnl, Q, QD, TAU, TAURAW, SAT, TIP, last_u):
    """The loop of ``simulate_closed_loop`` for an OpenLoopController (UTAB: τ per sample)."""
    n = x.shape[0] // 2
    nj = UTAB.shape[1]
    ws = _workspace(n)
    y = np.empty(2 * n)
    tip2 = np.empty(2)
    u = np.empty(nj)
    sat = np.empty(nj, np.bool_)
    applied = np.empty(nj)
    for k in range(nsteps + 1):
        _record_state(k, x, pmod, Q, QD, TIP, tip2)
        smc._motor_clamp(UTAB[k], x[n:n + nj], cstall, cnl, u, sat)
        for i in range(nj):
            TAURAW[k, i] = UTAB[k, i]
            SAT[k, i] = sat[i]
            last_u[i] = u[i]
        if k < nsteps:
            status = _plant_step(x, y, u, applied, dt, substeps, pmod, m_p, i_p, stall,
                                 no_load, ws)
            if status != _OK:
                return status, k
            for i in range(nj):
                TAU[k, i] = applied[i]
        else:
            for i in range(nj):
                TAU[k, i] = u[i]
    return _OK, nsteps


_JITTED = (_rk4_ws, _tip, _workspace, _plant_step, _record_state, _smc_trial, _open_loop_trial)


def _guard_cache() -> None:
    """Drop this module's numba cache when a module it compiles in has changed.

    numba's cache is keyed on this file only; the trial kernels embed
    ``smc._closed_loop_step`` and ``_kernels._solve_spd``, so an edit there must
    invalidate them too (a stamp of those sources is kept beside the cache).
    """
    try:
        h = hashlib.sha1()
        for mod in (smc, _kernels):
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
    """controller.reference(t_k) for every sample, as ClosedLoopController.step sees it."""
    ref = controller.reference
    nj = controller.arm.n_joints
    if type(ref) is smc._Reference:
        kk = np.round(t / ref.dt).astype(np.int64)
        ok = (kk >= 0) & (kk < ref.q.shape[0])
        kk_c = np.where(ok, kk, 0)
        ok &= np.abs(t - kk_c * ref.dt) <= 1e-9 * np.maximum(1.0, np.abs(t))
        out = [np.ascontiguousarray(a[kk_c], dtype=float) for a in (ref.q, ref.qd, ref.qdd)]
        rest = np.nonzero(~ok)[0]
    else:
        out = [np.empty((t.size, nj)) for _ in range(3)]
        rest = np.arange(t.size)
    for k in rest:
        for dst, val in zip(out, ref(float(t[k]))):
            dst[k] = val
    return out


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
             plant_model(plant_arm.kernel_model, n), float(plant_arm.payload_mass), float(plant_arm.payload_inertia),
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
    QR, QDR, QDDR = _grid_reference(c, rec["t"])
    m, o, s = c.smc.model, c.observer, c.smc
    qfh, qdfh = np.empty((nsteps + 1, nfc)), np.empty((nsteps + 1, nfc))
    tip = np.empty((nsteps + 1, 2))
    last_u = np.zeros(nj)
    status, k = _smc_trial(*plant, sel, m.km, m.m_lo, m.m_hi, m.i_p, m.use_range,
                           QR, QDR, QDDR, s.lam, s.lambda_prime, s.K, s.phi, c._swi,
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
