"""Documented defaults of the sliding-mode controller and observer (MLCC paper eq. 8, 27, 35).

* λ = 10 s⁻¹, K = 25 rad/s² per joint (the paper's Table 1 values).
* Φ = 0.1 rad/s. The sampled boundary-layer loop is, at high frequency,
  ė⁺ ≈ ė − dt (λ + K/Φ) M̄_true⁻¹ M̂ ė, stable only if dt (λ + K/Φ) ρ < 2 with
  ρ = max eig(M̄_plant⁻¹ M̂). The unmodelled second modes make the plant's
  high-frequency inertia (its Schur complement over both modes) much smaller
  than the 1-mode nominal M̄, so ρ is several units on the Table 1 arm: a narrower
  layer (Φ = 0.05) breaks the bound and gives a period-2 (500 Hz) limit cycle;
  Φ = 0.1 keeps it with unchanged tip error. A wider layer only loses
  robustness (eq. 30).
* Λ' = 0 (DEFAULT_LAMBDA_P). With pinned–pinned modes the joint angle is the
  chord angle of its link, so link i's own modes do not move link i's tip:
  the diagonal coupling (link i → joint i) changes the sliding variable without
  changing the tip error. The tip depends on q_f only through the tip slopes
  α_i = φ'_i(L)·q_f,i rotating the next link (tip(q) = rigid_tip(q1, q2+α1)
  exactly); the "tip output" coupling Λ'[i+1, link i] = φ'_i(L) makes s the tip
  error, but that output is non-collocated (non-minimum-phase zero dynamics)
  and, treated as a disturbance (eq. 10), Λ' q̈_f injects the mode
  acceleration (ω²q_f) into ṡ, far above K. Small negative scalar values gain
  little, positive or large ones chatter or go unstable, and the tip coupling
  φ'(L) is unstable (as the non-minimum-phase argument predicts). Λ' = 0 keeps
  the collocated joint-angle surface whose zero dynamics (eq. 7) are stable.
  Scalar Λ' means link i's modes on joint i; a full (n_joints × n_modes) matrix
  is accepted (:func:`flexarm_control.law.tip_slope_coupling` builds one).
* DEFAULT_TRAJECTORY: joint-space rest-to-rest quintic (0, 0) → (1, 0.5) rad
  in 2 s, held 1 s (simulate 3 s). It exercises the motor envelope without
  saturating it and leaves room for the payload search. Horizontal plane (no gravity).
* Observer gains: see :mod:`flexarm_control.observer` for why the default lowers
  the paper's k12.
"""

from __future__ import annotations

#: documented default reference (usable with flexarm_control.trajectories.make_trajectory)
DEFAULT_TRAJECTORY = {"type": "quintic", "q0": [0.0, 0.0], "qf": [1.0, 0.5], "duration": 2.0}
#: simulated time for the default trajectory (1 s of hold after the motion)
DEFAULT_DURATION = 3.0
DEFAULT_LAMBDA = 10.0
DEFAULT_K = 25.0
DEFAULT_PHI = 0.1
DEFAULT_LAMBDA_P = 0.0
#: the MLCC paper's observer gains (equivalent-injection rate k22/k12 = 1 1/s)
PAPER_OBSERVER_GAINS = {"k11": 100.0, "k12": 1e5, "k21": 100.0, "k22": 1e5}
#: default: paper gains with k12 = 1e3 (rate 100 1/s); see flexarm_control.observer
DEFAULT_OBSERVER_GAINS = {"k11": 100.0, "k12": 1e3, "k21": 100.0, "k22": 1e5}
#: switching function of the SMC law: sat (boundary layer, eq. 27) or sign (eq. 15)
SWITCHING = {"sat": 0, "sign": 1}
