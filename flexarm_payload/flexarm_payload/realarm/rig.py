"""The rig's controller configured for an arm, and its check against a recording.

:func:`rig_config` builds the :class:`~flexarm_control.state_feedback.ChainConfig` of the
Quanser rig for an arm (K_defl = (2/3) L/T from each link's length and thickness).
:func:`commands_from_log` recomputes the logged current commands from the logged measured
signals: hub angles through the chain's rate filter, the logged deflection signals as the
2 Hz filter's output and their forward difference as its derivative output (with forward
Euler the filter's state obeys y_{k+1} = y_k + dt·ẏ_k exactly, so this is the rig's
deflection rate, not an approximation; the last sample has none and is left out).
"""

from __future__ import annotations

import numpy as np

from flexarm_control.state_feedback import ChainConfig, chain_config, hub_rates, k_defl, lqr_current


def rig_config(arm_params, feedback: str = "fsf", **overrides) -> ChainConfig:
    """The rig's chain for ``arm_params`` (one stage per link; thickness needed)."""
    values = [k_defl(link.length, link.thickness) for link in arm_params.links]
    return chain_config(k_defl_values=values, feedback=feedback, **overrides)


def commands_from_log(recording, config: ChainConfig) -> np.ndarray:
    """(N − 1, n) current commands (A) the law gives for the logged signals, samples 0..N−2."""
    theta = recording.hub_angle
    rates = hub_rates(theta, config)
    defl = recording.deflection
    defl_rate = np.diff(defl, axis=0) / config.dt
    x = np.stack([theta[:-1], defl[:-1], rates[:-1], defl_rate], axis=2)
    return lqr_current(config, recording.hub_reference[:-1], x)[1]
