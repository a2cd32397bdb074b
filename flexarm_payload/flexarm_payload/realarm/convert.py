"""A rig recording to a rosbag2 MCAP bag on the suite's topics, and back.

Topics (names and types in :mod:`flexarm_sim.graph`, its rig block), one message per sample
of a signal, log time = stamp = the sample's time since the recording's start:

* ``joint_states``: ``joint1..n``, position = encoder hub angles (rad; joint 2 relative to
  link 1's tip), no velocity or effort (the rig logs none);
* ``effort_controller/commands``: the commanded motor currents (A), one per joint — the arm
  file's ``command: current`` (NaN for a joint whose current file does not cover the time);
* ``rig/motor_current``: the measured currents (A) in ``effort`` (NaN likewise);
* ``rig/hub_reference``: the reference hub angles (rad);
* ``rig/deflection_signal``: ``link1..n``, the rig's deflection signals θ12, θ22 (rad).

``custom_data`` of the bag: ``flexarm.rig_recording`` = the export prefix, ``flexarm.source``.
:func:`read_recording` accepts such a bag (directory or bare ``.mcap``) or an export folder.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .export import Channel, Recording, RecordingError, read_export

PREFIX_KEY = "flexarm.rig_recording"
SOURCE_KEY = "flexarm.source"


def _ns(t) -> np.ndarray:
    return np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def _joint_state(graph, t_ns, names, position=(), effort=()):
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp = graph.stamp(int(t_ns))
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.effort = [float(v) for v in effort]
    return msg


def _current_grid(rec: Recording):
    """The union of the current files' times (ns) and (commanded, measured) per joint, NaN
    where a joint's file does not cover a time."""
    times = np.unique(np.concatenate([_ns(c.t) for c in rec.currents]))
    cmd = np.full((times.size, len(rec.currents)), np.nan)
    meas = np.full_like(cmd, np.nan)
    for j, ch in enumerate(rec.currents):
        idx = np.searchsorted(times, _ns(ch.t))
        cmd[idx, j], meas[idx, j] = ch.reference, ch.measured
    return times, cmd, meas


def write_recording_bag(rec: Recording, out, *, overwrite: bool = False) -> Path:
    """Write ``rec`` as a bag directory ``out``; returns its path."""
    from flexarm_sim import graph
    from std_msgs.msg import Float64MultiArray

    from ..bag import BagWriter
    if rec.t[0] < 0.0:
        raise RecordingError(rec.source, f"the run starts at t = {rec.t[0]} s < 0: bag log times start at 0")
    n = rec.hub_angle.shape[1]
    joints = [f"joint{i + 1}" for i in range(n)]
    links = [f"link{i + 1}" for i in range(n)]
    custom = {PREFIX_KEY: rec.prefix, SOURCE_KEY: rec.source}
    with BagWriter(out, overwrite=overwrite, custom_data=custom) as bag:
        for topic in graph.RIG_TOPICS:
            bag.add_topic(topic.in_namespace(), topic.type_name)
        times, cmd, meas = _current_grid(rec)
        angle_ns = _ns(rec.t)
        # samples in log-time order: at equal times the angle topics first, then the currents
        events = sorted([(int(t), 0, k) for k, t in enumerate(angle_ns)]
                        + [(int(t), 1, k) for k, t in enumerate(times)])
        for t_ns, kind, k in events:
            if kind == 0:
                bag.write(graph.JOINT_STATES.in_namespace(),
                          _joint_state(graph, t_ns, joints, rec.hub_angle[k]), t_ns)
                bag.write(graph.RIG_HUB_REFERENCE.in_namespace(),
                          _joint_state(graph, t_ns, joints, rec.hub_reference[k]), t_ns)
                bag.write(graph.RIG_DEFLECTION_SIGNAL.in_namespace(),
                          _joint_state(graph, t_ns, links, rec.deflection[k]), t_ns)
            else:
                bag.write(graph.EFFORT_COMMANDS.in_namespace(),
                          Float64MultiArray(data=[float(v) for v in cmd[k]]), t_ns)
                bag.write(graph.RIG_MOTOR_CURRENT.in_namespace(),
                          _joint_state(graph, t_ns, joints, effort=meas[k]), t_ns)
    return Path(out)


def _series(messages, field):
    t = np.array([m[0] for m in messages], dtype=np.int64)
    values = np.array([getattr(m[1], field) for m in messages], dtype=float)
    return t, values


def read_recording_bag(path) -> Recording:
    """The :class:`Recording` of a bag written by :func:`write_recording_bag`."""
    from flexarm_sim import graph

    from ..bag import BagError, bag_info, read_bag
    try:
        info = bag_info(path)
        names = {t.in_namespace(): t.name for t in graph.RIG_TOPICS}
        missing = sorted(set(names) - set(info["topics"]))
        if missing:
            raise RecordingError(path, f"not a rig recording: no topics {missing}")
        got = {t.name: [] for t in graph.RIG_TOPICS}
        for m in read_bag(path):
            if m.topic in names:
                got[names[m.topic]].append((m.t_ns, m.decode()))
    except BagError as exc:
        raise RecordingError(path, exc.reason) from None
    t, theta = _series(got[graph.JOINT_STATES.name], "position")
    t_ref, ref = _series(got[graph.RIG_HUB_REFERENCE.name], "position")
    t_def, defl = _series(got[graph.RIG_DEFLECTION_SIGNAL.name], "position")
    if not (t.size >= 2 and np.array_equal(t, t_ref) and np.array_equal(t, t_def)):
        raise RecordingError(path, "joint_states, rig/hub_reference and rig/deflection_signal must have "
                                   "the same samples (>= 2)")
    tc = np.array([m[0] for m in got[graph.EFFORT_COMMANDS.name]], dtype=np.int64)
    cmd = np.array([m[1].data for m in got[graph.EFFORT_COMMANDS.name]], dtype=float)
    tm, meas = _series(got[graph.RIG_MOTOR_CURRENT.name], "effort")
    if not np.array_equal(tc, tm) or cmd.ndim != 2 or cmd.shape != meas.shape or cmd.shape[1] != theta.shape[1]:
        raise RecordingError(path, "effort_controller/commands and rig/motor_current must have the same "
                                   "samples, one value per joint")
    channels = []
    for j in range(cmd.shape[1]):
        cover = np.isfinite(cmd[:, j])
        channels.append(Channel(tc[cover] * 1e-9, cmd[cover, j], meas[cover, j]))
    prefix = info["custom_data"].get(PREFIX_KEY, "")
    return Recording(prefix=prefix, source=str(path), t=t * 1e-9, hub_reference=ref, hub_angle=theta,
                     deflection=defl, currents=tuple(channels))


def read_recording(run, prefix: str | None = None) -> Recording:
    """A recording from ``run``: an export folder (``prefix`` selects its set) or a bag.
    A bag whose prefix is not ``prefix`` (when given) is refused."""
    path = Path(run)
    if path.is_dir() and not (path / "metadata.yaml").is_file() and not any(path.glob("*.mcap")):
        return read_export(path, prefix)
    rec = read_recording_bag(path)
    if prefix is not None and rec.prefix and rec.prefix != prefix:
        raise RecordingError(path, f"the bag holds the {rec.prefix!r} recording, not {prefix!r}")
    return rec


def main(argv=None) -> int:
    """``flexarm-rig-to-bag FOLDER --out BAG [--prefix P] [--overwrite]``; exit 2 on bad input."""
    ap = argparse.ArgumentParser(prog="flexarm-rig-to-bag", description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", help="export folder (data_<prefix>_{th11,th12,th21,th22,Im1,Im2}.mat)")
    ap.add_argument("--out", required=True, help="bag directory to write")
    ap.add_argument("--prefix", default=None, help="which recording of the folder (e.g. fsf, psf)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing bag")
    args = ap.parse_args(argv)
    try:
        rec = read_export(args.folder, args.prefix)
        out = write_recording_bag(rec, args.out, overwrite=args.overwrite)
    except (RecordingError, FileExistsError) as exc:
        print(f"flexarm-rig-to-bag: {exc}", file=sys.stderr)
        return 2
    print(f"{out}: {rec.t.size} samples of {rec.prefix!r} ({rec.t[-1] - rec.t[0]:.3f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
