"""Reading a folder in the rig's export layout into a :class:`Recording` (SI units).

The Quanser 2DSFL software exports one MATLAB file per signal,
``data_<prefix>_<signal>.mat`` with ``<signal>`` in ``th11, th12, th21, th22, Im1, Im2``
(``../shared/realarm/quanser_2dsfl/README.md``), each holding one ``N x 3`` array
``data_<signal>``: time (s), reference (angles) or commanded current, measured value;
angles in degrees, currents in amperes. The four angle files share one time column; a
current file may cover only part of the run (its own time column says which).

A :class:`Recording` holds the same signals in radians and amperes. A malformed folder is
refused with :class:`RecordingError` naming the file and the reason (missing file, wrong
shape, non-finite values, time not increasing, mixed prefixes).
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np

#: the angle signals (degrees in the files), stage by stage: hub angle, deflection signal
ANGLE_SIGNALS = ("th11", "th12", "th21", "th22")
#: the motor-current signals (amperes), joint by joint
CURRENT_SIGNALS = ("Im1", "Im2")
SIGNALS = ANGLE_SIGNALS + CURRENT_SIGNALS
_FILE = re.compile(r"^data_(?P<prefix>[A-Za-z0-9]+)_(?P<signal>th11|th12|th21|th22|Im1|Im2)\.mat$")


class RecordingError(ValueError):
    """A folder, file or bag that is not a recording of the rig; ``str``: ``<where>: <reason>``."""

    def __init__(self, where, reason: str):
        self.where, self.reason = str(where), reason
        super().__init__(f"{where}: {reason}")


@dataclasses.dataclass(frozen=True)
class Channel:
    """One exported signal: ``t`` (s, increasing), ``reference`` (the reference angle, or
    the commanded current) and ``measured``, in rad or A."""

    t: np.ndarray
    reference: np.ndarray
    measured: np.ndarray


@dataclasses.dataclass(frozen=True)
class Recording:
    """One run of the rig, SI units.

    ``t``: the angle signals' time (s); ``hub_reference``, ``hub_angle``: (N, 2) stage 1/2
    reference and encoder hub angles (rad; stage 2 relative to link 1's tip);
    ``deflection``: (N, 2) the rig's deflection signals θ12, θ22 (rad: the 2 Hz-filtered,
    bias-removed K_defl·strain, not raw strain); ``currents``: one :class:`Channel` per
    motor (commanded, measured current in A, on its own time column). ``prefix``: the
    files' prefix (``fsf``, ``psf``); ``source``: where it was read from.
    """

    prefix: str
    source: str
    t: np.ndarray
    hub_reference: np.ndarray
    hub_angle: np.ndarray
    deflection: np.ndarray
    currents: tuple

    @property
    def dt(self) -> float:
        """The sample period (s): the median step of ``t``."""
        return float(np.median(np.diff(self.t)))

    def current_on_grid(self, joint: int, which: str = "reference") -> np.ndarray:
        """Joint ``joint``'s commanded (``reference``) or ``measured`` current on ``t``:
        NaN where its file does not cover the time."""
        ch = self.currents[joint]
        out = np.full(self.t.size, np.nan)
        idx = np.searchsorted(self.t, ch.t)
        ok = (idx < self.t.size) & (np.abs(self.t[np.minimum(idx, self.t.size - 1)] - ch.t) < 1e-6)
        out[idx[ok]] = getattr(ch, which)[ok]
        return out

    def sliced(self, t_end: float) -> "Recording":
        """The first ``t_end`` seconds (samples with t <= t_end)."""
        keep = self.t <= t_end + 1e-9
        cur = tuple(Channel(c.t[c.t <= t_end + 1e-9], c.reference[c.t <= t_end + 1e-9],
                            c.measured[c.t <= t_end + 1e-9]) for c in self.currents)
        return dataclasses.replace(self, t=self.t[keep], hub_reference=self.hub_reference[keep],
                                   hub_angle=self.hub_angle[keep], deflection=self.deflection[keep],
                                   currents=cur)


def export_prefixes(folder) -> list[str]:
    """The prefixes of the export files in ``folder`` (sorted)."""
    return sorted({m["prefix"] for p in Path(folder).iterdir() if (m := _FILE.match(p.name))})


def _load_array(path: Path, signal: str) -> np.ndarray:
    from scipy.io import loadmat
    try:
        content = loadmat(str(path))
    except Exception as exc:  # noqa: BLE001 - scipy raises several types for a bad file
        raise RecordingError(path, f"not a readable MATLAB file ({exc})") from None
    arrays = {k: v for k, v in content.items() if not k.startswith("__")}
    name = f"data_{signal}"
    if name not in arrays:
        raise RecordingError(path, f"no variable {name!r} (has {sorted(arrays)})")
    arr = arrays[name]
    if not isinstance(arr, np.ndarray) or arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 2:
        raise RecordingError(path, f"{name} must be an N x 3 array (time, reference, measured) with "
                                   f"N >= 2, got shape {getattr(arr, 'shape', None)}")
    try:
        arr = np.asarray(arr, dtype=float)
    except (TypeError, ValueError):
        raise RecordingError(path, f"{name} is not numeric") from None
    if not np.all(np.isfinite(arr)):
        raise RecordingError(path, f"{name} has NaN or inf values")
    if not np.all(np.diff(arr[:, 0]) > 0.0):
        k = int(np.argmax(np.diff(arr[:, 0]) <= 0.0))
        raise RecordingError(path, f"time column not increasing at row {k + 1} "
                                   f"({arr[k, 0]!r} then {arr[k + 1, 0]!r})")
    return arr


def read_export(folder, prefix: str | None = None) -> Recording:
    """The recording of ``folder`` (export layout) with ``prefix``; without a prefix the
    folder must hold exactly one set. RecordingError names the fault."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RecordingError(folder, "not a folder (an export folder holds data_<prefix>_<signal>.mat)")
    found = export_prefixes(folder)
    if prefix is None:
        if not found:
            raise RecordingError(folder, f"no export files data_<prefix>_{{{','.join(SIGNALS)}}}.mat")
        if len(found) > 1:
            raise RecordingError(folder, f"mixed prefixes {found}: choose one (e.g. --feedback {found[0]})")
        prefix = found[0]
    arrays = {}
    for signal in SIGNALS:
        path = folder / f"data_{prefix}_{signal}.mat"
        if not path.is_file():
            raise RecordingError(path, f"missing file (prefixes present: {found})")
        arrays[signal] = _load_array(path, signal)
    t = arrays["th11"][:, 0]
    for signal in ANGLE_SIGNALS[1:]:
        other = arrays[signal][:, 0]
        if other.shape != t.shape or not np.allclose(other, t, rtol=0.0, atol=1e-9):
            raise RecordingError(folder / f"data_{prefix}_{signal}.mat",
                                 "time column differs from th11's (the angle files share one time base)")
    for signal in CURRENT_SIGNALS:
        tc = arrays[signal][:, 0]
        if tc[0] < t[0] - 1e-9 or tc[-1] > t[-1] + 1e-9:
            raise RecordingError(folder / f"data_{prefix}_{signal}.mat",
                                 f"time column [{tc[0]}, {tc[-1]}] s lies outside the run [{t[0]}, {t[-1]}] s")
    rad = math.pi / 180.0
    return Recording(
        prefix=prefix, source=str(folder), t=t.copy(),
        hub_reference=np.stack([arrays["th11"][:, 1], arrays["th21"][:, 1]], axis=1) * rad,
        hub_angle=np.stack([arrays["th11"][:, 2], arrays["th21"][:, 2]], axis=1) * rad,
        deflection=np.stack([arrays["th12"][:, 2], arrays["th22"][:, 2]], axis=1) * rad,
        currents=tuple(Channel(arrays[s][:, 0].copy(), arrays[s][:, 1].copy(), arrays[s][:, 2].copy())
                       for s in CURRENT_SIGNALS))
