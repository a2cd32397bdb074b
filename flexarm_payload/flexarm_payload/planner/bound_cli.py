"""``flexarm-bound``: the payload upper bound of :mod:`flexarm_payload.planner.payload_bound` on
the task of a parameters file (the one ``flexarm-mlcc`` reads), for one or more torque meshes.

Example::

    flexarm-bound --params-file flexarm_payload/config/demo.yaml --hold 20 10 --out out/bound

Writes ``<out>/bound.json`` (per mesh: payload, verdict of the re-simulation, wall time, SLP
log) and ``<out>/tau_hold<h>.csv`` (t, τ_1..τ_n of the torque history). Exit status 0, 2 on a
bad parameters file, 3 when a mesh's history does not pass the verdict.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from ..cli import _apply_overrides, config_from_sections, load_params_file
from .payload_bound import BoundSettings, payload_bound


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='flexarm-bound', description=__doc__.split('\n\n')[0])
    p.add_argument('--params-file', help='ROS 2 parameters file (plant/controller/search)')
    p.add_argument('--set', action='append', metavar='SECTION.NAME=VALUE', help='override one setting')
    p.add_argument('--hold', nargs='+', type=int, default=[10],
                   help='torque mesh(es): control periods per torque block (default 10)')
    p.add_argument('--m-start', type=float, default=BoundSettings.m_start, help='payload of the first guess (kg)')
    p.add_argument('--max-iter', type=int, default=BoundSettings.max_iter)
    p.add_argument('--out', default='out/bound', help='output folder')
    p.add_argument('--quiet', action='store_true')
    args = p.parse_args(argv)
    say = (lambda _m: None) if args.quiet else (lambda m: print(m, flush=True))
    try:
        sections = load_params_file(args.params_file) if args.params_file else {}
        _apply_overrides(sections, args.set)
        config = config_from_sections(sections)
    except ValueError as exc:
        print(f'flexarm-bound: {exc}', file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {'params_file': args.params_file, 'overrides': args.set or [], 'meshes': []}
    status = 0
    for hold in args.hold:
        settings = BoundSettings(hold=hold, m_start=args.m_start, max_iter=args.max_iter)
        say(f'torque mesh: {hold} control period(s) per block')
        res = payload_bound(config, settings, progress=say)
        v = res.verdict
        say(f'hold {hold}: bound {res.payload:.6f} kg ({res.message}), {v.summary()}, '
            f'{res.wall_time:.1f} s')
        np.savetxt(out / f'tau_hold{hold}.csv', np.column_stack([res.t, res.tau]), delimiter=',',
                   header='t,' + ','.join(f'tau{j + 1}' for j in range(res.tau.shape[1])), comments='')
        doc['meshes'].append({
            'hold': hold, 'payload_kg': res.payload, 'converged': res.converged, 'message': res.message,
            'passed': v.passed, 'max_deviation_m': v.max_deviation, 'max_torque_ratio': v.max_torque_ratio,
            'binding_constraint': v.binding_constraint, 'wall_time_s': res.wall_time,
            'settings': dataclasses.asdict(res.settings),
            'iterations': [dict(zip(('payload_kg', 'violation', 'trust', 'accepted', 'step_kg'),
                                    (float(a), float(b), float(c), bool(d), float(e))))
                           for a, b, c, d, e in res.iterations]})
        (out / 'bound.json').write_text(json.dumps(doc, indent=2))
        if not v.passed:
            status = 3
    return status


if __name__ == '__main__':
    sys.exit(main())
