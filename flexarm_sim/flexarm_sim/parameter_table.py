"""Declared-once parameter tables: one entry per node parameter, usable with or without ROS.

A node declares exactly the entries of its table as ROS parameters
(:func:`flexarm_sim.graph.declare_settings`: description, range, choices, read-only; a
value :meth:`Setting.refusal` refuses is refused at start-up and by set_parameters),
and the same table validates and completes a settings dict outside ROS
(:func:`validate`), so the node and the in-process tools accept the same values.
The type of a parameter is the type of its default; a default that depends on the arm
is a function of the arm's :class:`~flexarm_sim.params.ArmParams`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Setting:
    """One parameter: name, default (its type is the parameter's), description (with the unit),
    closed range [lo, hi] (rcl enforces it for numbers), allowed choices, read-only flag."""

    name: str
    default: object
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple | None = None
    read_only: bool = False

    def refusal(self, value) -> str | None:
        """Why ``value`` is not allowed for this parameter (None: allowed)."""
        if self.choices and value not in self.choices:
            return f"{self.name} must be one of {self.choices}, got {value!r}"
        if self.lo is not None and not (self.lo <= value <= self.hi):
            return f"{self.name} must be within [{self.lo}, {self.hi}], got {value!r}"
        return None


def defaults(table, arm=None) -> dict:
    """{name: default} of a table (arm-dependent defaults evaluated for ``arm``)."""
    return {s.name: s.default(arm) if callable(s.default) else s.default for s in table}


def validate(table, values: dict | None, owner: str, arm=None) -> dict:
    """The full settings dict (defaults completed) of ``values``; ValueError names the first
    unknown name or refused value (``owner`` says whose settings, e.g. "controller")."""
    values = dict(values or {})
    merged = defaults(table, arm)
    unknown = set(values) - set(merged)
    if unknown:
        raise ValueError(f"unknown {owner} settings {sorted(unknown)}")
    merged.update(values)
    for s in table:
        reason = s.refusal(merged[s.name])
        if reason:
            raise ValueError(reason)
    return merged
