"""Least-squares identification of an arm file's uncertain parameters from one recording.

The parameters that can be identified are declared once, in :data:`IDENTIFIABLE`: a name, the
field of :class:`~flexarm_sim.params.ArmParams` it sets (replaced with ``dataclasses.replace``,
so every identified arm is validated like an arm file), bounds, a typical scale and whether it is
fitted by default. A ``scale`` parameter multiplies the arm file's value (an EI factor), a
``value`` parameter replaces it.

The fit (:func:`identify`) minimises, with ``scipy.optimize.least_squares`` (trust-region
reflective, bounds, ``x_scale``, finite-difference Jacobian), the residual of the simulated
against the measured signals, each signal divided by its scale (default: its RMS) and by the
square root of its number of samples, so that the cost is ½ Σ_signals (RMS error / scale)²;
optional scalar features (e.g. ring-down frequencies) add ½ ((simulated − measured) / scale)² each.
Samples measured as NaN are left out (a current file may cover part of a run only).

Uncertainty (ordinary weighted least squares, e.g. Seber & Wild, *Nonlinear Regression*, §2.1):
cov = s² (JᵀJ)⁻¹ with s² = 2·cost / (m − p) and J the residual's Jacobian at the optimum, over
the parameters not at a bound (those are flagged, their errors reported as NaN). This assumes
independent residual samples; a model error that is correlated in time (the usual case on real
recordings) makes these standard errors optimistic.
"""

from __future__ import annotations

import dataclasses
import math
import re
import time
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy.optimize import least_squares

from flexarm_sim.params import ArmParams, ParameterError


@dataclass(frozen=True)
class Identifiable:
    """One row of the table: ``{i}`` in ``name`` and ``field`` is the 1-based / 0-based index of
    a link (``per="link"``), joint (``per="joint"``) or strain gauge (``per="gauge"``);
    ``per="arm"`` with ``field`` containing ``[*]`` sets that field on every link. ``relative``:
    bounds and scale are multiples of the arm file's value (a ``value`` parameter whose arm-file
    value is 0 is then unavailable)."""

    name: str
    description: str
    field: str
    per: str
    kind: str
    bounds: tuple[float, float]
    scale: float
    default: bool = True
    relative: bool = False


#: The identifiable parameters (issue 11 item 7). ``density`` is off by default: the frequencies
#: depend on EI/ρ, so with an EI factor per link it is identified only through the link masses
#: (small against tip bodies); ask for it with ``--params``. ``tip_offset`` (off by default): where a
#: tip body's centre sits (the Quanser's end block: an assumption). ``coulomb_velocity`` (off by default):
#: a smaller v_c sticks harder (a hub under a torque below τ_c creeps at about v_c) and costs
#: substeps (the plant's rule counts the slope τ_c/v_c). ``gauge_gain`` (off by default): a gauge's
#: calibration (Quanser's strain per volt is "estimated"); it scales the simulated reading, which a
#: full-state feedback loop feeds back.
IDENTIFIABLE = (
    Identifiable("density", "plate density / the arm file's (scales every link's linear_density)",
                 "links[*].linear_density", "arm", "scale", (0.5, 2.0), 0.1, default=False),
    Identifiable("ei_factor{n}", "flexural rigidity of link {n} / the arm file's",
                 "links[{i}].flexural_rigidity", "link", "scale", (0.2, 5.0), 0.1),
    Identifiable("tip_inertia{n}", "rotary inertia of link {n}'s tip body (kg m^2)",
                 "links[{i}].tip_body.inertia", "link", "value", (0.2, 5.0), 0.1, relative=True),
    Identifiable("tip_offset{n}", "offset of link {n}'s tip body's centre along the tip frame (m)",
                 "links[{i}].tip_body.offset", "link", "value", (-0.05, 0.05), 0.01, default=False),
    Identifiable("viscous{n}", "viscous friction of joint {n} (N m s/rad)",
                 "joints[{i}].viscous_friction", "joint", "value", (0.0, 10.0), 0.1),
    Identifiable("coulomb{n}", "Coulomb friction of joint {n} (N m)",
                 "joints[{i}].coulomb_friction", "joint", "value", (0.0, 2.0), 0.05),
    Identifiable("coulomb_velocity{n}", "regularisation speed of joint {n}'s Coulomb term / the arm file's",
                 "joints[{i}].coulomb_velocity", "joint", "scale", (0.05, 2.0), 0.1, default=False),
    Identifiable("damping{n}", "modal damping ratio of link {n}'s modes",
                 "links[{i}].modal_damping", "link", "value", (0.0, 1.0), 0.01),
    Identifiable("gauge_gain{n}", "calibration gain of strain gauge {n} / the arm file's",
                 "sensors.strain_gauges[{i}].gain", "gauge", "scale", (0.25, 4.0), 0.1, default=False),
)


@dataclass(frozen=True)
class Parameter:
    """An identifiable parameter of one arm: the table row made concrete."""

    name: str
    description: str
    fields: tuple[str, ...]
    kind: str
    documented: float
    lower: float
    upper: float
    scale: float
    default: bool

    def initial(self) -> float:
        """The arm file's value (1 for a factor), moved into the bounds."""
        start = 1.0 if self.kind == "scale" else self.documented
        return float(min(max(start, self.lower), self.upper))


class IdentificationError(ValueError):
    """A request the identification cannot serve (unknown parameter, no data, ...)."""


# ------------------------------------------------------------------------- field paths
_STEP = re.compile(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$")


def _steps(path: str):
    for part in path.split("."):
        match = _STEP.match(part)
        if not match:
            raise IdentificationError(f"bad field path {path!r}")
        yield match.group(1), None if match.group(2) is None else int(match.group(2))


def get_field(obj, path: str):
    """The value at ``path`` (e.g. ``links[0].tip_body.inertia``); AttributeError/IndexError if absent."""
    for name, index in _steps(path):
        obj = getattr(obj, name)
        if index is not None:
            obj = obj[index]
    return obj


def replace_field(obj, path: str, value):
    """A copy of the (nested, frozen) dataclass ``obj`` with ``path`` set to ``value``."""
    (name, index), *rest = list(_steps(path))
    tail = ".".join(path.split(".")[1:])
    child = getattr(obj, name)
    if index is None:
        new = replace_field(child, tail, value) if rest else value
    else:
        items = list(child)
        items[index] = replace_field(items[index], tail, value) if rest else value
        new = tuple(items)
    return dataclasses.replace(obj, **{name: new})


def _available(arm: ArmParams, path: str) -> bool:
    try:
        value = get_field(arm, path)
    except (AttributeError, IndexError, TypeError):
        return False
    return value is not None and not isinstance(value, bool) and isinstance(value, (int, float))


# ------------------------------------------------------------------------- the table on one arm
def parameters_of(arm: ArmParams) -> list[Parameter]:
    """Every identifiable parameter this arm has (a field the arm lacks, e.g. a tip body, is skipped)."""
    out = []
    gauges = arm.sensors.strain_gauges if arm.sensors is not None else ()
    counts = {"arm": 1, "link": len(arm.links), "joint": len(arm.joints), "gauge": len(gauges)}
    for row in IDENTIFIABLE:
        count = counts[row.per]
        for i in range(count):
            if row.per == "arm":
                fields = tuple(row.field.replace("[*]", f"[{k}]") for k in range(len(arm.links)))
            else:
                fields = (row.field.format(i=i),)
            if not all(_available(arm, f) for f in fields):
                continue
            documented = float(get_field(arm, fields[0]))
            lower, upper, scale = row.bounds[0], row.bounds[1], row.scale
            if row.relative:
                if documented <= 0.0:
                    continue
                lower, upper, scale = lower * documented, upper * documented, scale * documented
            out.append(Parameter(row.name.format(n=i + 1), row.description.format(n=i + 1), fields,
                                 row.kind, documented, float(lower), float(upper), float(scale), row.default))
    return out


def select(arm: ArmParams, names: Sequence[str] | None = None) -> list[Parameter]:
    """The parameters to fit: ``names`` (refused if one is not identifiable on this arm) or the defaults."""
    known = {p.name: p for p in parameters_of(arm)}
    if names is None:
        chosen = [p for p in known.values() if p.default]
    else:
        unknown = [n for n in names if n not in known]
        if unknown:
            raise IdentificationError(f"--params: {unknown} not identifiable on arm {arm.name!r}; "
                                      f"identifiable: {sorted(known)}")
        if len(set(names)) != len(names):
            raise IdentificationError(f"--params: a parameter is named twice in {list(names)}")
        chosen = [known[n] for n in names]
    if not chosen:
        raise IdentificationError(f"no parameter to identify on arm {arm.name!r}")
    return chosen


def apply(arm: ArmParams, parameters: Sequence[Parameter], values) -> ArmParams:
    """``arm`` with each parameter set to its value (a factor multiplies the arm file's value)."""
    for p, v in zip(parameters, values):
        for f in p.fields:
            base = float(get_field(arm, f)) if p.kind == "scale" else 0.0
            arm = replace_field(arm, f, base * float(v) if p.kind == "scale" else float(v))
    return arm


# ------------------------------------------------------------------------- residual
@dataclass(frozen=True)
class Target:
    """Measured signals (name -> samples, NaN = not measured), their scales and a decimation stride."""

    signals: Mapping[str, np.ndarray]
    scales: Mapping[str, float]
    stride: int = 1
    #: measured scalar features (e.g. ring-down frequencies), name -> (value, scale): each adds
    #: (simulated − measured)/scale to the residual, so a feature at its scale adds ½ to the cost
    features: Mapping[str, tuple[float, float]] = dataclasses.field(default_factory=dict)

    @classmethod
    def from_signals(cls, signals: Mapping[str, np.ndarray], scales: Mapping[str, float] | None = None,
                     stride: int = 1, features: Mapping[str, tuple[float, float]] | None = None) -> "Target":
        """Scales default to each signal's RMS over its measured samples."""
        if not signals:
            raise IdentificationError("no measured signal to fit")
        if int(stride) != stride or stride < 1:
            raise IdentificationError(f"stride must be an integer >= 1, got {stride!r}")
        arrays, out_scales = {}, {}
        for name, values in signals.items():
            arr = np.asarray(values, dtype=float).ravel()
            finite = arr[np.isfinite(arr)]
            if finite.size == 0:
                raise IdentificationError(f"measured signal {name!r} has no finite sample")
            scale = (scales or {}).get(name, float(np.sqrt(np.mean(finite ** 2))))
            if not (math.isfinite(scale) and scale > 0.0):
                raise IdentificationError(f"signal {name!r}: scale must be > 0, got {scale!r}")
            arrays[name], out_scales[name] = arr, float(scale)
        checked = {}
        for name, (value, scale) in (features or {}).items():
            if name in arrays:
                raise IdentificationError(f"feature {name!r} has the name of a signal")
            if not (math.isfinite(value) and math.isfinite(scale) and scale > 0.0):
                raise IdentificationError(f"feature {name!r}: needs a finite value and a scale > 0, "
                                          f"got {value!r}, {scale!r}")
            checked[name] = (float(value), float(scale))
        return cls(arrays, out_scales, int(stride), checked)

    def residual(self, simulated: Mapping[str, np.ndarray]) -> np.ndarray:
        """(simulated − measured) / (scale·√n) over the measured samples of every signal."""
        parts = []
        for name, measured in self.signals.items():
            if name not in simulated:
                raise IdentificationError(f"the simulation returned no signal {name!r}")
            sim = np.asarray(simulated[name], dtype=float).ravel()
            if sim.shape != measured.shape:
                raise IdentificationError(f"signal {name!r}: simulated {sim.shape} vs measured {measured.shape}")
            meas = measured[:: self.stride]
            keep = np.isfinite(meas)
            error = sim[:: self.stride][keep] - meas[keep]
            parts.append(error / (self.scales[name] * math.sqrt(keep.sum())))
        parts.append(np.array([self.feature_error(name, simulated) / scale
                               for name, (_, scale) in self.features.items()]))
        return np.concatenate(parts)

    #: the residual of a feature the simulation could not measure (NaN): FEATURE_MISSING scales
    FEATURE_MISSING = 10.0

    def feature_error(self, name: str, simulated: Mapping) -> float:
        """simulated − measured of feature ``name``; a non-finite simulated value (the feature not
        found in the simulation) counts as FEATURE_MISSING scales off."""
        if name not in simulated:
            raise IdentificationError(f"the simulation returned no feature {name!r}")
        value, scale = self.features[name]
        sim = float(simulated[name])
        return sim - value if math.isfinite(sim) else self.FEATURE_MISSING * scale

    def rms_errors(self, simulated: Mapping[str, np.ndarray]) -> dict[str, float]:
        """RMS of simulated − measured per signal, over all measured samples (no stride); per
        feature, |simulated − measured|."""
        out = {}
        for name, measured in self.signals.items():
            keep = np.isfinite(measured)
            err = np.asarray(simulated[name], dtype=float).ravel()[keep] - measured[keep]
            out[name] = float(np.sqrt(np.mean(err ** 2)))
        for name in self.features:
            out[name] = abs(self.feature_error(name, simulated))
        return out


# ------------------------------------------------------------------------- the fit
@dataclass
class Identification:
    """Result of :func:`identify` (``to_dict`` gives identify.json's estimates part)."""

    parameters: list[Parameter]
    initial: np.ndarray
    estimate: np.ndarray
    std_error: np.ndarray
    correlation: np.ndarray
    at_bound: np.ndarray
    cost_before: float
    cost_after: float
    rms_before: dict
    rms_after: dict
    n_residuals: int
    nfev: int
    njev: int
    status: int
    message: str
    wall_s: float
    simulation_s: float
    arm: ArmParams

    def to_dict(self) -> dict:
        names = [p.name for p in self.parameters]
        return {
            "parameters": [{
                "name": p.name, "description": p.description, "fields": list(p.fields), "kind": p.kind,
                "documented": p.documented, "initial": float(x0), "estimate": float(x),
                "value": float(x) * p.documented if p.kind == "scale" else float(x),
                "std_error": _finite_or_none(s), "bounds": [p.lower, p.upper], "at_bound": bool(b)}
                for p, x0, x, s, b in zip(self.parameters, self.initial, self.estimate, self.std_error,
                                          self.at_bound)],
            "correlation": {"names": names, "matrix": [[_finite_or_none(v) for v in row]
                                                       for row in self.correlation]},
            "cost_before": self.cost_before, "cost_after": self.cost_after,
            "rms_error_before": self.rms_before, "rms_error_after": self.rms_after,
            "n_residuals": self.n_residuals, "function_evaluations": self.nfev,
            "jacobian_evaluations": self.njev, "status": self.status, "message": self.message,
            "wall_s": self.wall_s, "one_simulation_s": self.simulation_s,
        }


def _finite_or_none(v):
    v = float(v)
    return v if math.isfinite(v) else None


def covariance(jac: np.ndarray, cost: float, free: np.ndarray) -> np.ndarray:
    """s² (JᵀJ)⁻¹ over the free columns (NaN rows/columns for the others), s² = 2 cost / (m − p)."""
    n = jac.shape[1]
    cov = np.full((n, n), np.nan)
    j = jac[:, free]
    dof = jac.shape[0] - j.shape[1]
    if j.shape[1] == 0 or dof <= 0:
        return cov
    s2 = 2.0 * cost / dof
    cov[np.ix_(free, free)] = s2 * np.linalg.pinv(j.T @ j)
    return cov


def identify(arm: ArmParams, simulate: Callable[[ArmParams], Mapping[str, np.ndarray]], target: Target,
             parameters: Sequence[Parameter] | None = None, *, max_nfev: int = 100,
             diff_step: float = 1e-3, tol: float = 1e-6, verbose: int = 0,
             start: Mapping[str, float] | None = None) -> Identification:
    """Fit ``parameters`` (default: the table's defaults on ``arm``) so that ``simulate(arm)``
    matches ``target``; returns the estimates, their uncertainty and the identified arm.

    ``start``: start values by parameter name (default each parameter's :meth:`Parameter.initial`).
    ``diff_step``: relative finite-difference step of the Jacobian (large enough to step over a
    quantised sensor's steps). ``simulate`` may raise ParameterError for a parameter set that is
    not an arm; a simulation that fails otherwise propagates.
    """
    parameters = list(parameters if parameters is not None else select(arm))
    unknown = set(start or {}) - {p.name for p in parameters}
    if unknown:
        raise IdentificationError(f"start values for parameters not fitted: {sorted(unknown)}")
    x0 = np.array([float((start or {}).get(p.name, p.initial())) for p in parameters])
    lower = np.array([p.lower for p in parameters])
    upper = np.array([p.upper for p in parameters])
    timing = []

    def fun(x):
        start = time.perf_counter()
        sim = simulate(apply(arm, parameters, x))
        timing.append(time.perf_counter() - start)
        return target.residual(sim)

    t0 = time.perf_counter()
    sim0 = simulate(apply(arm, parameters, x0))
    r0 = target.residual(sim0)
    res = least_squares(fun, x0, bounds=(lower, upper), x_scale=np.array([p.scale for p in parameters]),
                        diff_step=diff_step, max_nfev=max_nfev, xtol=tol, ftol=tol, gtol=tol, verbose=verbose)
    wall = time.perf_counter() - t0
    at_bound = res.active_mask != 0
    cov = covariance(res.jac, res.cost, ~at_bound)
    std = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    identified = apply(arm, parameters, res.x)
    return Identification(parameters, x0, res.x, std, corr, at_bound, float(0.5 * r0 @ r0), float(res.cost),
                          target.rms_errors(sim0), target.rms_errors(simulate(identified)), int(r0.size),
                          int(res.nfev), int(res.njev or 0), int(res.status), str(res.message), wall,
                          float(np.median(timing)) if timing else float("nan"), identified)


__all__ = ["IDENTIFIABLE", "Identifiable", "Identification", "IdentificationError", "Parameter", "ParameterError",
           "Target", "apply", "covariance", "get_field", "identify", "parameters_of", "replace_field", "select"]
