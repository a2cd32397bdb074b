"""Stepping the arm one control period at a time (the plant's integrator).

A motor driver samples the command (a torque, or a current where the arm file says
``motor.command: current``) once per control period and holds it (zero-order hold);
the motor delivers only what its envelope allows at the joint speed of every instant
of the period (:mod:`flexarm_sim.motor`; the RK4 path limits at every stage).
"""

from __future__ import annotations

import numpy as np

from . import kernels
from .model import FlexibleArm
from .motor import clamp_torque
from .refusals import Refused

INTEGRATORS = ("rk4", "dop853")
#: ``substeps`` value meaning "chosen by :func:`auto_substeps`" (the default everywhere)
AUTO_SUBSTEPS = 0
DEFAULT_SUBSTEPS = AUTO_SUBSTEPS
#: the fewest RK4 steps per control period :func:`auto_substeps` picks: the forced response's
#: accuracy against a DOP853 reference (README, make bench's plant_accuracy_tip_mm_*), which
#: the eigenvalue bound alone does not measure
MIN_AUTO_SUBSTEPS = 4
#: RK4's stability limit on the real axis (|1 + z + z²/2 + z³/6 + z⁴/24| = 1 at z = −2.785;
#: on the imaginary axis it is 2√2 = 2.83)
RK4_STABILITY_LIMIT = 2.785
#: h·max|λ| ≤ RK4_STABILITY_LIMIT / this: a factor 2 from the stability limit
AUTO_SUBSTEPS_MARGIN = 2.0


def linearised_spectral_radius(arm: FlexibleArm) -> float:
    """max |λ| of the arm's dynamics linearised at q = 0, q̇ = 0 without payload, over the
    joints free and the joints locked: λ of [[0, I], [−M⁻¹K, −M⁻¹D]] with D the modal damping
    and joint friction plus the motor envelope's slope K2 on each joint rate (T_s/ω_nl, MLCC
    eq. 42–43, or the back-EMF slope of a current-driven motor, when the torque is at the envelope)
    and the regularised Coulomb term's slope at rest, τ_c/v_c (d/dq̇ of τ_c tanh(q̇/v_c) at q̇ = 0:
    a small v_c, a stiffer stick, is a fast real eigenvalue). A payload only adds mass, which lowers
    every frequency (Rayleigh), so this bound holds for every payload.
    """
    n, nj = arm.n_dof, arm.n_joints
    M, h, out = np.empty((n, n)), np.empty(n), np.empty(3)
    kernels.mass_bias(np.zeros(n), np.zeros(n), arm.kernel_model, 0.0, 0.0, M, h, out)
    K = arm.kernel_model.stiffness
    D = arm.kernel_model.damping.copy()
    D[range(nj), range(nj)] += arm.params.motor_limits().k2
    D[range(nj), range(nj)] += [j.coulomb_friction / j.coulomb_velocity for j in arm.params.joints]
    radius = 0.0
    for block in (slice(0, n), slice(nj, n)):
        m = block.stop - block.start
        if m == 0:
            continue
        Mi_K = np.linalg.solve(M[block, block], K[block, block])
        Mi_D = np.linalg.solve(M[block, block], D[block, block])
        A = np.block([[np.zeros((m, m)), np.eye(m)], [-Mi_K, -Mi_D]])
        radius = max(radius, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return radius


def auto_substeps(arm: FlexibleArm, control_period: float) -> int:
    """RK4 steps per control period from the fastest eigenvalue of the linearised arm
    (:func:`linearised_spectral_radius`): the fewest with h·max|λ| ≤ 2.785/2 (half RK4's
    stability limit: the fastest, truncation-level mode stays stable and is damped numerically
    by at most a few per cent per step; the slower, physical modes are accurate), and at least
    :data:`MIN_AUTO_SUBSTEPS`. Independent of the payload (see the spectral radius)."""
    bound = RK4_STABILITY_LIMIT / AUTO_SUBSTEPS_MARGIN
    radius = arm.payload_free("linearised_spectral_radius", linearised_spectral_radius)
    needed = int(np.ceil(float(control_period) * radius / bound))
    return max(MIN_AUTO_SUBSTEPS, needed)


def resolve_substeps(substeps, arm: FlexibleArm, control_period: float) -> int:
    """``substeps`` as an int ≥ 1: :data:`AUTO_SUBSTEPS` (0) means :func:`auto_substeps`;
    ValueError for a negative or non-integer value."""
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 0:
        raise ValueError(f"substeps must be an integer >= 0 (0: auto), got {substeps!r}")
    return auto_substeps(arm, control_period) if int(substeps) == AUTO_SUBSTEPS else int(substeps)


class SimulationError(RuntimeError):
    """The integration produced a non-finite state (the state is left unchanged)."""


def validate_command(tau, n_joints: int) -> np.ndarray:
    """A torque command as a finite float vector of length ``n_joints``, or
    :class:`~flexarm_sim.refusals.Refused` (a ValueError) naming the fault."""
    try:
        arr = np.asarray(tau, dtype=float)
    except (TypeError, ValueError):
        raise Refused("non-numeric commands", f"torque command is not numeric: {tau!r}") from None
    if arr.shape != (n_joints,):
        raise Refused("commands of the wrong size",
                      f"torque command needs {n_joints} values, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise Refused("non-finite commands", f"torque command contains NaN or inf: {arr.tolist()}")
    return arr


class Simulator:
    """Integrates a :class:`FlexibleArm` over fixed control periods.

    ``integrator="rk4"`` uses ``substeps`` classical Runge–Kutta steps per
    period (compiled; 0 = :func:`auto_substeps`); ``"dop853"`` uses scipy's adaptive DOP853 with
    ``rtol``/``atol`` (slow; a reference).
    """

    def __init__(self, arm: FlexibleArm, control_period: float, *, substeps: int = DEFAULT_SUBSTEPS,
                 integrator: str = "rk4", rtol: float = 1e-9, atol: float = 1e-12,
                 apply_envelope: bool = True):
        if not control_period > 0.0:
            raise ValueError(f"control_period must be > 0, got {control_period!r}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        self.arm = arm
        self.control_period = float(control_period)
        self.substeps = resolve_substeps(substeps, arm, self.control_period)
        self.integrator = integrator
        self.rtol, self.atol = rtol, atol
        self.apply_envelope = apply_envelope
        km = arm.kernel_model
        self.limits = km.motor  # the motors the kernel integrates with
        self._km = km if apply_envelope else km._replace(clamp=np.zeros(1, dtype=np.int64))
        #: the state [q, q̇], one array for the simulator's life (a step writes it in place)
        self.state = np.zeros(2 * arm.n_dof)
        # rk4 periods go through one kernels.periods generator (made by prepare()): its command,
        # work arrays and outputs
        self._command, self._applied = np.zeros(arm.n_joints), np.zeros(arm.n_joints)
        self._tip, self._status = np.zeros(2), np.zeros(1, dtype=np.int64)
        self._periods = None
        self.reset()

    def prepare(self) -> "Simulator":
        """Make the compiled stepping ready now (numba compiles it, or loads it from its cache, for
        this arm's shape the first time): :meth:`step` does it at its first call otherwise. A node
        calls it before it answers its first sample; a caller that only reads the simulator's
        settings and state never pays for it."""
        if self._periods is None and self.integrator == "rk4":
            arm = self.arm
            self._periods = kernels.periods(self.state, self._command, self.control_period, int(self.substeps),
                                            self._km, float(arm.payload_mass), float(arm.payload_inertia),
                                            np.empty_like(self.state), self._applied, self._tip, self._status)
        return self

    def reset(self, q0=None, qd0=None) -> None:
        """Back to time 0 at state (q0, q̇0); joint-only vectors leave the modes at rest."""
        q, qd = self._full(q0), self._full(qd0)
        self.state[: self.arm.n_dof] = q
        self.state[self.arm.n_dof:] = qd
        self._tip[:] = self.arm.tip_position(q)
        self.step_count = 0
        self.applied_torque = np.zeros(self.arm.n_joints)

    def _full(self, values) -> np.ndarray:
        out = np.zeros(self.arm.n_dof)
        if values is None:
            return out
        values = np.asarray(values, dtype=float).ravel()
        if values.size not in (self.arm.n_joints, self.arm.n_dof) or not np.all(np.isfinite(values)):
            raise ValueError(f"initial state needs {self.arm.n_joints} or {self.arm.n_dof} "
                             f"finite values, got {values.tolist()}")
        out[: values.size] = values
        return out

    @property
    def time(self) -> float:
        return self.step_count * self.control_period

    @property
    def q(self) -> np.ndarray:
        return self.state[: self.arm.n_dof]

    @property
    def qd(self) -> np.ndarray:
        return self.state[self.arm.n_dof:]

    @property
    def tip_position(self) -> np.ndarray:
        """The end effector's (x, y) at the current state (FlexibleArm.tip_position)."""
        return self._tip.copy()

    def envelope_clamp(self, command) -> np.ndarray:
        """The torque the motors deliver for ``command`` (torque or current, as the arm's
        motors take it) at the current joint speed."""
        tau = self.limits.command_gain * np.asarray(command, dtype=float)
        if not self.apply_envelope:
            return tau
        return clamp_torque(tau, self.qd[: self.arm.n_joints], self.limits)

    def step(self, tau_command) -> np.ndarray:
        """Advance one control period under the held command; returns the applied torque
        (the torque at the start of the period; within it the limit follows the joint speed)."""
        command = validate_command(tau_command, self.arm.n_joints)
        if self.integrator == "rk4":
            self._command[:] = command
            self.prepare()
            next(self._periods)
            finite = self._status[0] == kernels.STEP_OK
            applied = self._applied.copy()
        else:
            applied = self.envelope_clamp(command)
            new_state = self._dop853(self.state, command)
            finite = bool(np.all(np.isfinite(new_state)))
            if finite:
                self.state[:] = new_state
                self._tip[:] = self.arm.tip_position(self.q)
        if not finite:
            raise SimulationError(f"non-finite state after step {self.step_count}; "
                                  "reduce the control period or raise substeps")
        self.step_count += 1
        self.applied_torque = applied
        return applied

    def run(self, torques) -> tuple[np.ndarray, np.ndarray]:
        """Advance len(torques) periods in one compiled call (rk4): (states, applied torques).

        ``states[0]`` is the state before, ``states[k+1]`` after command k; the same numbers
        as calling :meth:`step` for each row.
        """
        if self.integrator != "rk4":
            raise ValueError("run() needs the rk4 integrator")
        taus = np.ascontiguousarray(torques, dtype=float)
        if taus.ndim != 2 or taus.shape[1] != self.arm.n_joints or not np.all(np.isfinite(taus)):
            raise ValueError(f"torques must be a finite (k, {self.arm.n_joints}) array, got {taus.shape}")
        states = np.empty((taus.shape[0] + 1, self.state.size))
        applied = np.empty_like(taus)
        arm = self.arm
        kernels.rollout(self.state, taus, self.control_period, self.substeps, self._km,
                        arm.payload_mass, arm.payload_inertia, states, applied)
        if not np.all(np.isfinite(states[-1])):
            raise SimulationError("non-finite state during run(); reduce the control period or raise substeps")
        self.state[:] = states[-1]
        self._tip[:] = arm.tip_position(self.q)
        self.step_count += taus.shape[0]
        if taus.shape[0]:
            self.applied_torque = applied[-1].copy()
        return states, applied

    def _dop853(self, state, command):
        from scipy.integrate import solve_ivp  # here: the reference integrator only (a slow import)

        arm = self.arm
        n, nj = arm.n_dof, arm.n_joints
        tau_of = (lambda qd: clamp_torque(self.limits.command_gain * command, qd[:nj], self.limits)) \
            if self.apply_envelope else (lambda qd: self.limits.command_gain * command)

        def rhs(_t, y):
            return np.concatenate([y[n:], arm.forward_dynamics(y[:n], y[n:], tau_of(y[n:]))])

        sol = solve_ivp(rhs, (0.0, self.control_period), state, method="DOP853",
                        rtol=self.rtol, atol=self.atol)
        return sol.y[:, -1]
