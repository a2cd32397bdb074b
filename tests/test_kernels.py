"""The compiled dynamics kernel's paths against each other and against the numpy reference."""

import numpy as np
import pytest

from flexarm_sim import kernels
from flexarm_sim.symbolic import mass_bias_np

from tests.reference_rk4 import rk4_reference
from tests.test_model import ARMS, random_states


def _reference_accel(km, m_p, i_p, q, qd, tau):
    """q̈ from the independent numpy dynamics (flexarm_sim.symbolic) and LAPACK."""
    M, h = mass_bias_np(km, m_p, i_p, q, qd)
    b = -np.asarray(h, float)
    b[:tau.shape[0]] += tau
    return np.linalg.solve(np.asarray(M, float), b)


@pytest.mark.parametrize("name", ARMS)
def test_integrator_path_equals_full_path_bit_for_bit_and_reference(name):
    """The RK4 path of the one dynamics pass (lower triangle of M, loops sized at compile time) gives q̈ bit for bit equal to the full path's M, h with the kernel's
    Cholesky, and equal to the numpy reference to 1e-12."""
    arm = ARMS[name]()
    km, m_p, i_p, n = arm.kernel_model, arm.payload_mass, arm.payload_inertia, arm.n_dof
    rng = np.random.default_rng(3)
    for q, qd in random_states(arm, 10, rng):
        tau = rng.normal(0.0, 20.0, arm.n_joints)
        M, h, out = np.empty((n, n)), np.empty(n), np.empty(3)
        kernels.mass_bias(q, qd, km, m_p, i_p, M, h, out)
        b = -h
        b[:arm.n_joints] += tau
        L, full = M.copy(), np.empty(n)
        kernels.cholesky_factor(L)
        kernels.cholesky_solve(L, b, full)
        qdd = np.empty(n)
        kernels.accel(q, qd, tau, km, m_p, i_p, qdd)
        assert np.array_equal(qdd, full)
        ref = _reference_accel(km, m_p, i_p, q, qd, tau)
        assert np.max(np.abs(qdd - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


@pytest.mark.parametrize("name", ARMS)
def test_rk4_step_matches_numpy_rk4_of_the_reference_dynamics(name):
    arm = ARMS[name]()
    km, m_p, i_p, n = arm.kernel_model, arm.payload_mass, arm.payload_inertia, arm.n_dof
    km = km._replace(clamp=np.zeros(1, dtype=np.int64))  # τ as given (the motor limit: test_motor_models)
    rng = np.random.default_rng(5)
    dt, substeps = 1e-3, 4
    for q, qd in random_states(arm, 3, rng):
        tau = rng.normal(0.0, 20.0, arm.n_joints)
        x = np.concatenate([q, qd])
        y = x.copy()
        kernels.rk4_step(y, tau, dt, substeps, km, m_p, i_p)

        def f(s):
            return np.concatenate([s[n:], _reference_accel(km, m_p, i_p, s[:n], s[n:], tau)])

        z = rk4_reference(f, x, dt, substeps)
        assert np.max(np.abs(y - z)) <= 1e-12 * max(1.0, np.max(np.abs(z)))


def test_stack_arrays_have_the_shape_asked_for_and_are_c_contiguous():
    from numba import njit
    from flexarm_sim.jit_cache import stack_array

    @njit
    def fill(dims):
        a = stack_array(dims, "2,n")
        b = stack_array(dims, "n")
        for i in range(a.shape[0]):
            for k in range(a.shape[1]):
                a[i, k] = 10 * i + k
        for k in range(b.shape[0]):
            b[k] = a[1, k]
        return a.shape, a.strides, a.flags.c_contiguous, b.sum()

    shape, strides, contiguous, total = fill((0,) * 3)
    assert shape == (2, 3) and strides == (24, 8) and contiguous
    assert total == 10 + 11 + 12


def test_numbas_inliner_copies_a_callees_scope_once_per_copy():
    from numba import njit
    from numba.core import inline_closurecall
    from numba.core.compiler import run_frontend
    from flexarm_sim import jit_cache

    assert isinstance(inline_closurecall.copy, jit_cache._BlockCopier)  # installed for this numba

    def branchy(x):
        y = 0.0
        for i in range(3):
            if x > i:
                y += x
            else:
                y -= 1.0
        return y

    blocks = run_frontend(branchy).blocks
    copier = inline_closurecall.copy
    copies = [copier.deepcopy(block) for block in blocks.values()]
    again = [copier.deepcopy(block) for block in copies]
    copier.memos.clear()
    assert len(blocks) > 3 and len({id(c.scope) for c in copies}) == 1 and len({id(c.scope) for c in again}) == 1
    assert copies[0].scope is not next(iter(blocks.values())).scope and again[0].scope is not copies[0].scope
    assert [list(map(str, c.body)) for c in copies] == [list(map(str, b.body)) for b in blocks.values()]

    inner = njit(inline='always')(branchy)

    @njit
    def outer(x):
        return inner(x) + inner(x + 1.0)

    assert outer(1.5) == branchy(1.5) + branchy(2.5)
