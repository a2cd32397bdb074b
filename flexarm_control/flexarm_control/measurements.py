"""Which plant samples the controller uses: names, sizes and plausibility (plain Python, no ROS).

A ``joint_states`` sample must name exactly the arm's joints and a ``strain_gauges`` sample
its modes (the nominal model's ``link<i>_mode<j>``; further modes of the same links, which
a plant with more modes per link measures, are not used), in any order, without unknown
or repeated names, with one position (and, for the joints, one velocity) per name.

A sample is plausible when every value is finite, every joint rate is within
:data:`RATE_LIMIT` times its motor's no-load speed (a motor drives its joint no faster
than that, MLCC paper eq. 42–43; the margin leaves room for the links' coupling) and every
modal amplitude within its link's length (a deflection as long as the link is no small
vibration of it). Anything else is a sensor fault, refused, so that one bad sample cannot
make the controller's state non-finite (the observer integrates what it is given).
"""

from __future__ import annotations

import functools
import re

import numpy as np

from flexarm_sim.refusals import Refused

#: joint rates up to this multiple of the motor's no-load speed are plausible
RATE_LIMIT = 10.0


_MODE = re.compile(r"link([1-9][0-9]*)_mode[1-9][0-9]*")


def further_modes(n_links: int):
    """The names a strain sample may hold besides the model's modes: modes of its ``n_links`` links."""
    return lambda name: (m := _MODE.fullmatch(name)) is not None and int(m.group(1)) <= n_links


def select(msg_names, position, velocity, names, with_velocity: bool, extra=lambda name: False):
    """(positions, velocities or None) of ``names`` from a JointState's arrays; Refused
    if the message's names repeat one, lack one of ``names`` or hold one that is neither a name
    nor ``extra`` (a predicate), or an array does not match the names."""
    idx = _index(tuple(msg_names), tuple(names), extra)
    pos = np.asarray(position, dtype=float)
    vel = np.asarray(velocity, dtype=float)
    if pos.size != len(msg_names) or (with_velocity and vel.size != len(msg_names)):
        raise Refused("samples with wrong sizes", "position/velocity arrays do not match the names")
    return pos[idx], (vel[idx] if with_velocity else None)


@functools.lru_cache(maxsize=32)  # a publisher sends one list of names: checked once
def _index(msg_names: tuple, names: tuple, extra) -> list:
    """Where each of ``names`` is in ``msg_names``; Refused as :func:`select` says."""
    faults = {"missing": [n for n in names if n not in msg_names],
              "unknown": [n for n in msg_names if n not in names and not extra(n)],
              "repeated": sorted({n for n in msg_names if msg_names.count(n) > 1})}
    found = {what: names_found for what, names_found in faults.items() if names_found}
    if found:
        said = ", ".join(f"{what} {names_found}" for what, names_found in found.items())
        raise Refused(f"samples with {next(iter(found))} names", f"{said} in {list(msg_names)}")
    return [msg_names.index(n) for n in names]


class Plausibility:
    """The plausibility bounds of an arm's samples (module doc)."""

    def __init__(self, arm):
        self.rate_max = RATE_LIMIT * arm.params.motor_limits().no_load_speed
        self.amplitude_max = np.repeat([link.length for link in arm.params.links], arm.modes_per_link)

    def check(self, q_r, qd_r, q_f) -> None:
        """Refused unless the sample (joint angles, rates, modal amplitudes) is plausible."""
        if not np.isfinite(np.concatenate((q_r, qd_r, q_f))).all():
            raise Refused("non-finite samples", "NaN or inf in the measurement")
        if np.any(np.abs(qd_r) > self.rate_max):
            raise Refused("implausible samples", f"joint rates {qd_r.tolist()} rad/s beyond "
                                   f"{RATE_LIMIT:g} x the no-load speeds")
        if np.any(np.abs(q_f) > self.amplitude_max):
            raise Refused("implausible samples", f"modal amplitudes {q_f.tolist()} beyond the "
                                   "link lengths")
