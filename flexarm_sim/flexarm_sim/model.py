"""The flexible-arm model: mass matrix, bias, forward dynamics, kinematics, energy.

Generalised coordinates ``q = [q_1..q_n, q_11..q_1m1, q_21..]``: joint angles
(relative, rad) then modal amplitudes link by link (m), as in the MLCC paper
(q = [q_r; q_f], eq. 1–2), Yao 1993 (z, eq. 5) and Robotica 2009 (Q, eq. 3).
The model is the Lagrangian assumed-modes model of those papers with payload
mass and rotary inertia at the tip, lumped joint masses and hub inertias
(Yao 1993 eq. 1–2), rigid tip bodies carried by the links' tip frames and geared motors'
rotors turning relative to their stators; see :mod:`flexarm_sim.kernels` for the formulation.
"""

from __future__ import annotations

from typing import Any, Callable, Hashable

import numpy as np

from . import kernels
from .kinematics import planar_fk
from .modes import LinkModes
from .params import ArmParams


def tip_loads(params: ArmParams) -> list[tuple[float, float, float]]:
    """(m_t, S_t, J_t) of each link's tip load for ``clamped_loaded`` shapes: mass, first
    moment and rotary inertia about the link tip, in the tip frame, at q = 0.

    The load of link i is the rigid body that its tip carries when the joints are locked
    and the outboard links are straight and rigid: its ``tip_body``, the next joint's
    lumped mass and hub inertia, and the outboard links (each a uniform rod along the
    tip frame's x axis) with their own loads; the last link carries the arm file's
    payload. The model is exact for any basis; the load only chooses the basis (its
    convergence), so the shapes stay those of the arm file's payload when
    :meth:`FlexibleArm.with_payload` changes it.
    """
    links, joints = params.links, params.joints
    loads = []
    for i in range(len(links)):
        bodies = []  # (mass, centre of mass along the tip frame's x, inertia about it)
        start = 0.0  # where link k's root is, along link i's tip frame
        for k in range(i, len(links)):
            if k > i:
                bodies.append((links[k].linear_density * links[k].length,
                               start + 0.5 * links[k].length,
                               links[k].linear_density * links[k].length ** 3 / 12.0))
                start += links[k].length
            body = links[k].tip_body
            if body is not None:
                bodies.append((body.mass, start + body.offset, body.inertia))
            if k + 1 < len(links):  # the next joint, locked: its rotor turns with the tip frame too
                bodies.append((joints[k + 1].mass, start,
                               joints[k + 1].hub_inertia + joints[k + 1].drive.rotor_inertia))
        bodies.append((params.payload.mass, start, params.payload.inertia))
        loads.append((sum(m for m, _, _ in bodies), sum(m * x for m, x, _ in bodies),
                      sum(j + m * x * x for m, x, j in bodies)))
    return loads


def _as_vector(name, value, size):
    arr = np.ascontiguousarray(value, dtype=float)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    return arr


class FlexibleArm:
    """A planar flexible-link arm built from :class:`ArmParams`."""

    def __init__(self, params: ArmParams):
        self.params = params
        self.links = [LinkModes(p.mode_shape, p.n_modes, p.length, p.linear_density,
                                p.flexural_rigidity, load)
                      for p, load in zip(params.links, tip_loads(params))]
        self.n_joints = params.n_joints
        self.modes_per_link = tuple(p.n_modes for p in params.links)
        self.n_modes = sum(self.modes_per_link)
        self.n_dof = self.n_joints + self.n_modes
        self.payload_mass = params.payload.mass
        self.payload_inertia = params.payload.inertia
        self._km = self._build_kernel_model()
        self._payload_free: dict = {}  # shared with every with_payload twin (see payload_free)

    # ------------------------------------------------------------ structure
    @property
    def rigid(self) -> slice:
        """Index of the joint coordinates q_r in q."""
        return slice(0, self.n_joints)

    @property
    def flex(self) -> slice:
        """Index of the modal coordinates q_f in q."""
        return slice(self.n_joints, self.n_dof)

    def mode_offsets(self) -> list[int]:
        """Index in q of each link's first modal coordinate."""
        return list(self.n_joints + np.cumsum((0,) + self.modes_per_link[:-1]))

    def mode_names(self) -> list[str]:
        """``link<i>_mode<j>`` (1-based) for every modal coordinate, in q order."""
        return [f"link{i + 1}_mode{j + 1}" for i, m in enumerate(self.modes_per_link)
                for j in range(m)]

    def joint_names(self) -> list[str]:
        return [f"joint{i + 1}" for i in range(self.n_joints)]

    def payload_free(self, key: Hashable, compute: Callable[["FlexibleArm"], Any]) -> Any:
        """``compute(self)``, computed once for this arm and every :meth:`with_payload` twin of it
        (what does not depend on the payload: the substep rule's spectral radius, the mode shapes
        at a sensor's position)."""
        if key not in self._payload_free:
            self._payload_free[key] = compute(self)
        return self._payload_free[key]

    def with_payload(self, mass: float, inertia: float = 0.0) -> "FlexibleArm":
        """The same arm carrying another payload (shares the compiled model)."""
        twin = object.__new__(FlexibleArm)
        twin.__dict__.update(self.__dict__)
        twin.params = self.params.with_payload(mass, inertia)
        twin.payload_mass, twin.payload_inertia = twin.params.payload.mass, twin.params.payload.inertia
        return twin

    def _build_kernel_model(self) -> kernels.KernelModel:
        p, n, n_links = self.params, self.n_dof, self.n_joints
        width = 2 + max(self.modes_per_link)
        offsets = self.mode_offsets()
        # absolute angles θ_i = Σ_{k<=i} q_k + Σ_{k<i} α_k, α_k = φ'_k(L)·q_f,k
        angle = np.zeros((n_links, n))
        slope = np.zeros((n_links, n))
        for i, link in enumerate(self.links):
            slope[i, offsets[i]:offsets[i] + link.n_modes] = link.tip_slope
            angle[i, : i + 1] = 1.0
            angle[i] += slope[:i].sum(axis=0)
        tip_zeta = np.zeros((n_links, width))
        pts, gpts = [[] for _ in range(n_links)], [[] for _ in range(n_links)]
        for i, (link, lp) in enumerate(zip(self.links, p.links)):
            tip = np.zeros(width)
            tip[:2] = 1.0, lp.length
            tip[2:2 + link.n_modes] = link.tip_value
            tip_zeta[i] = tip
            # Ξ = Σ_k ζ_k ζ_kᵀ: the link's mass as a few exact virtual points
            lam, vec = np.linalg.eigh(link.moments)
            for k in range(len(lam)):
                zeta = np.zeros(width)
                zeta[:2 + link.n_modes] = np.sqrt(max(lam[k], 0.0)) * vec[:, k]
                pts[i].append((zeta, 1.0))
            first_moment = np.zeros(width)
            first_moment[:2 + link.n_modes] = link.moments[0]
            gpts[i].append((first_moment, 1.0))
            if i + 1 < n_links and p.joints[i + 1].mass > 0.0:
                # the next joint's lumped mass rides on this link's tip
                pts[i].append((tip, p.joints[i + 1].mass))
                gpts[i].append((tip, p.joints[i + 1].mass))
            body = lp.tip_body
            if body is not None and body.mass > 0.0:
                # the tip body's centre of mass: [L + d, φ(L) + d φ'(L)] in the link frame, i.e.
                # R(θ)[L, w(L)] + R(θ)[d, d α] with α = φ'(L) q: the small-slope composition of the
                # kernel (the exact R(θ + α)[d, 0] differs by O(d α²))
                com = tip.copy()
                com[1] += body.offset
                com[2:2 + link.n_modes] += body.offset * link.tip_slope
                pts[i].append((com, body.mass))
                gpts[i].append((com, body.mass))

        def pack(groups):
            start = np.cumsum([0] + [len(g) for g in groups]).astype(np.int64)
            flat = [item for g in groups for item in g]
            return start, np.array([z for z, _ in flat]), np.array([w for _, w in flat])

        pt_start, pt_zeta, pt_w = pack(pts)
        gp_start, gp_zeta, gp_w = pack(gpts)
        # hub i rotates with link i; a tip body with its link's tip frame (θ_i + α_i); a geared
        # rotor with its stator (the frame joint i is mounted on, at angle θ_i − q_i) plus K_g q_i
        rot = [(angle[i], j.hub_inertia) for i, j in enumerate(p.joints) if j.hub_inertia > 0.0]
        for i, drive in enumerate(j.drive for j in p.joints):
            if drive.rotor_inertia > 0.0:
                rotor = angle[i].copy()
                rotor[i] += drive.gear_ratio - 1.0
                rot.append((rotor, drive.rotor_inertia))
        rot += [(angle[i] + slope[i], lp.tip_body.inertia) for i, lp in enumerate(p.links)
                if lp.tip_body is not None and lp.tip_body.inertia > 0.0]
        rot_omega = np.array([row for row, _ in rot])
        rot_inertia = np.array([inertia for _, inertia in rot])
        stiffness = np.zeros((n, n))
        damping = np.zeros((n, n))
        for i, (link, lp, jp) in enumerate(zip(self.links, p.links, p.joints)):
            sl = slice(offsets[i], offsets[i] + link.n_modes)
            stiffness[sl, sl] = link.stiffness
            # modal damping ζ: c_j = 2 ζ sqrt(k_jj m_jj) on each mode of the link
            damping[sl, sl] = np.diag(2.0 * lp.modal_damping *
                                      np.sqrt(np.diag(link.stiffness) * np.diag(link.modal_mass)))
            damping[i, i] = jp.viscous_friction
        with_gravity = bool(np.any(np.asarray(p.gravity, dtype=float) != 0.0))
        return kernels.KernelModel(
            link_off=np.array(offsets, dtype=np.int64),
            link_nm=np.array(self.modes_per_link, dtype=np.int64),
            angle=angle, tip_zeta=tip_zeta,
            pt_start=pt_start, pt_zeta=pt_zeta, pt_w=pt_w,
            gp_start=gp_start, gp_zeta=gp_zeta, gp_w=gp_w,
            rot_omega=rot_omega.reshape(-1, n), rot_inertia=rot_inertia.reshape(-1),
            stiffness=stiffness, damping=damping,
            gravity=np.array(p.gravity, dtype=float),
            payload_omega=angle[-1] + slope[-1],
            cols=kernels.plant_columns(angle, offsets, self.modes_per_link, n),
            with_gravity=np.array([with_gravity], dtype=np.int64),
            **dict(zip(("seq_start", "seq_zeta", "seq_w", "seq_kind"), kernels.point_sequence(
                gp_start, gp_zeta, gp_w, tip_zeta, with_gravity))),
            link_xi=kernels.link_moments(pt_start, pt_zeta, pt_w),
            motor=p.motor_limits(), clamp=np.ones(1, dtype=np.int64),
            coulomb=np.array([j.coulomb_friction for j in p.joints], dtype=float),
            coulomb_v=np.array([j.coulomb_velocity for j in p.joints], dtype=float),
            with_coulomb=np.array([any(j.coulomb_friction > 0.0 for j in p.joints)], dtype=np.int64),
            dims=(0,) * n, joint_dims=(0,) * self.n_joints)

    @property
    def kernel_model(self) -> kernels.KernelModel:
        return self._km

    # ------------------------------------------------------------- dynamics
    def _evaluate(self, q, qd):
        q = _as_vector("q", q, self.n_dof)
        qd = _as_vector("qd", qd, self.n_dof)
        M = np.empty((self.n_dof, self.n_dof))
        h = np.empty(self.n_dof)
        out = np.empty(3)
        kernels.mass_bias(q, qd, self._km, self.payload_mass, self.payload_inertia, M, h, out)
        return M, h, out

    def mass_matrix(self, q) -> np.ndarray:
        """M(q), symmetric positive definite (MLCC paper eq. 1, property I)."""
        return self._evaluate(q, np.zeros(self.n_dof))[0]

    def bias(self, q, qd) -> np.ndarray:
        """N(q, q̇): Coriolis/centrifugal + elastic K q + gravity + damping/friction."""
        return self._evaluate(q, qd)[1]

    def mass_bias(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """M(q) and N(q, q̇) from one evaluation."""
        M, h, _ = self._evaluate(q, qd)
        return M, h

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """q̈ from M q̈ + N = [τ; 0] (MLCC paper eq. 1–2)."""
        q = _as_vector("q", q, self.n_dof)
        qd = _as_vector("qd", qd, self.n_dof)
        tau = _as_vector("tau", tau, self.n_joints)
        qdd = np.empty(self.n_dof)
        kernels.accel(q, qd, tau, self._km, self.payload_mass, self.payload_inertia, qdd)
        return qdd

    def stiffness_matrix(self) -> np.ndarray:
        return self._km.stiffness.copy()

    # ------------------------------------------------------------ kinematics
    def tip_position(self, q) -> np.ndarray:
        """End-effector (x, y) including link deflections (Yao 1993 eq. 21)."""
        out = np.empty(2)
        kernels.tip_position(_as_vector("q", q, self.n_dof), self._km, out)
        return out

    def rigid_tip_position(self, q_joints) -> np.ndarray:
        """End-effector (x, y) of the undeflected arm at joint angles q_r (eq. 22)."""
        q_joints = _as_vector("q_joints", q_joints, self.n_joints)
        return planar_fk(q_joints, [lp.length for lp in self.params.links])

    def link_angles(self, q) -> np.ndarray:
        """Absolute angle of each link frame (joint angles plus upstream tip slopes)."""
        return self._km.angle @ _as_vector("q", q, self.n_dof)

    def deflection(self, q, link: int, x) -> np.ndarray:
        """Transverse deflection w_i(x) of link ``link`` (0-based) in its own frame."""
        return self._modal_field(q, link, x, 0)

    def curvature(self, q, link: int, x) -> np.ndarray:
        """Curvature ∂²w_i/∂x² of link ``link`` at x (1/m)."""
        return self._modal_field(q, link, x, 2)

    def strain(self, q, link: int, x) -> np.ndarray:
        """Bending strain at the link surface, −(t/2)·w''(x); needs the link thickness."""
        thickness = self.params.links[link].thickness
        if thickness <= 0.0:
            raise ValueError(f"link {link} has no thickness: strain is undefined")
        return -0.5 * thickness * self.curvature(q, link, x)

    def _modal_field(self, q, link, x, derivative):
        q = _as_vector("q", q, self.n_dof)
        lm = self.links[link]
        off = self.mode_offsets()[link]
        if np.ndim(x) == 0:  # a sensor's position, asked every sample: clamped_loaded shapes cost a root search
            shapes = self.payload_free(("mode shapes at", link, float(x)), lambda _arm: lm.shapes(x))[derivative]
        else:
            shapes = lm.shapes(x)[derivative]
        return q[off:off + lm.n_modes] @ shapes

    # ---------------------------------------------------------------- energy
    def kinetic_energy(self, q, qd) -> float:
        M = self.mass_matrix(q)
        qd = _as_vector("qd", qd, self.n_dof)
        return 0.5 * float(qd @ M @ qd)

    def potential_energy(self, q) -> float:
        """Strain energy ½ qᵀKq plus gravity potential."""
        return float(self._evaluate(q, np.zeros(self.n_dof))[2][2])

    def energy(self, q, qd) -> float:
        """Total mechanical energy T + V (J)."""
        return self.kinetic_energy(q, qd) + self.potential_energy(q)

    # ------------------------------------------------------------ utilities
    def natural_frequencies(self, q=None) -> np.ndarray:
        """Frequencies (rad/s) of the modes with all joints locked at q_r."""
        from scipy.linalg import eigh
        q = np.zeros(self.n_dof) if q is None else q
        M = self.mass_matrix(q)[self.flex, self.flex]
        K = self._km.stiffness[self.flex, self.flex]
        return np.sqrt(np.abs(eigh(K, M, eigvals_only=True)))
