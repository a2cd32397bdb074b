"""Closed-loop payload search: a coarse sweep over the payload, then bisection (MLCC paper Fig. 3).

Pure library module, no ROS: it calls a trial function and reports a non-monotonic
pass/fail pattern instead of hiding it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from .verdict import finite_float

__all__ = ['SearchResult', 'search_max_payload']



@dataclass
class SearchResult:
    """Result of :func:`search_max_payload`.

    ``mlcc_kg``: largest payload that passed with every smaller tested payload
    of the sweep passing too (None when ``m_lo`` fails); ``bracket``:
    (last pass, first fail) after bisection (hi = inf when all passed);
    ``pattern``: pass/fail of the coarse sweep in payload order, at
    ``sweep_payloads``; ``monotonic``: all tested payloads (sweep and
    bisection), sorted, pass-then-fail; ``trials``: (payload, verdict) in
    the order used, cached/resumed ones included (``reused`` lists those).
    """

    mlcc_kg: Optional[float]
    bracket: Tuple[Optional[float], float]
    monotonic: bool
    pattern: List[bool]
    sweep_payloads: List[float]
    trials: List[Tuple[float, Any]]
    n_evaluated: int
    reused: List[float]
    status: str
    tol: float


def _passed(v) -> bool:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, dict):
        return bool(v['passed'])
    return bool(v.passed)


def _key(m: float) -> float:
    return round(float(m), 12)


def search_max_payload(trial_fn: Callable, m_lo: float, m_hi: float, coarse_points: int = 6,
                       tol: float = 0.01, done: Optional[Dict[float, Any]] = None,
                       vectorized: bool = False, max_trials: int = 200) -> SearchResult:
    """Coarse sweep over [m_lo, m_hi], then bisection between the last pass
    and the first fail to ``tol`` (kg).

    ``trial_fn(m) -> verdict`` (anything with ``.passed``, a dict with
    'passed', or a bool); with ``vectorized=True`` ``trial_fn(array) ->
    list of verdicts`` and the whole coarse sweep is one call.  No payload is
    evaluated twice; ``done`` maps finished payloads to verdicts (resume) and
    is updated in place with every new trial.  A non-monotonic sweep (e.g.
    pass-fail-pass) is reported (``monotonic=False``); the bisection then
    uses the first fail and the pass just below it, so ``mlcc_kg`` is the
    largest payload below which every tested payload passed.
    """
    m_lo = finite_float('m_lo', m_lo)
    m_hi = finite_float('m_hi', m_hi)
    tol = finite_float('tol', tol)
    if m_lo < 0:
        raise ValueError(f'm_lo must be >= 0, got {m_lo}')
    if m_hi <= m_lo:
        raise ValueError(f'm_hi must be > m_lo, got m_lo={m_lo}, m_hi={m_hi}')
    if tol <= 0:
        raise ValueError(f'tol must be > 0, got {tol}')
    if int(coarse_points) != coarse_points or coarse_points < 2:
        raise ValueError(f'coarse_points must be an integer >= 2, got {coarse_points!r}')
    cache: Dict[float, Any] = {}
    if done is not None:
        for m, v in done.items():
            mk = finite_float('done payload', m)
            cache[_key(mk)] = v
    trials: List[Tuple[float, Any]] = []
    reused: List[float] = []
    used = set()
    n_eval = 0

    def use(m, v, fresh):
        k = _key(m)
        if k in used:
            return
        used.add(k)
        trials.append((float(m), v))
        if not fresh:
            reused.append(float(m))

    def run(ms: List[float]) -> List[Any]:
        nonlocal n_eval
        todo = []
        for m in ms:
            k = _key(m)
            if k in cache:
                use(m, cache[k], False)
            elif k not in {_key(x) for x in todo}:
                todo.append(m)
        if todo:
            if n_eval + len(todo) > max_trials:
                raise RuntimeError(f'search exceeded max_trials={max_trials}')
            if vectorized:
                out = list(trial_fn(np.array(todo, dtype=float)))
                if len(out) != len(todo):
                    raise ValueError(f'vectorised trial_fn returned {len(out)} verdicts '
                                     f'for {len(todo)} payloads')
            else:
                out = [trial_fn(float(m)) for m in todo]
            for m, v in zip(todo, out):
                cache[_key(m)] = v
                if done is not None:
                    done[float(m)] = v
                use(m, v, True)
            n_eval += len(todo)
        return [cache[_key(m)] for m in ms]

    grid = [float(x) for x in np.linspace(m_lo, m_hi, int(coarse_points))]
    pattern = [_passed(v) for v in run(grid)]

    def monotone() -> bool:
        seen = sorted((m, _passed(v)) for m, v in trials)
        flags = [p for _, p in seen]
        return all(a or not b for a, b in zip(flags, flags[1:]))

    if not pattern[0]:
        return SearchResult(None, (None, grid[0]), monotone(), pattern, grid, trials, n_eval,
                            reused, 'below_range', tol)
    if all(pattern):
        return SearchResult(grid[-1], (grid[-1], math.inf), monotone(), pattern, grid, trials,
                            n_eval, reused, 'above_range', tol)
    i_fail = pattern.index(False)
    lo, hi = grid[i_fail - 1], grid[i_fail]
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if _passed(run([mid])[0]):
            lo = mid
        else:
            hi = mid
    mono = monotone()
    return SearchResult(lo, (lo, hi), mono, pattern, grid, trials, n_eval, reused,
                        'found' if mono else 'found_non_monotonic', tol)
