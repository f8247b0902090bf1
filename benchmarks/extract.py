"""Benchmark of ``optcal extract`` on a one-hour recording, against reading the bag alone (the floor).

A simulated session on ``examples/setup.toml`` and ``examples/truth.toml``
(``tests/recording_session.py``: minimum-jerk moves between random poses
about a pose the iiwa follows, settling, 5 s dwells; the limb's joints at
500 Hz, the iiwa's joints at 1 kHz with joint noise, the measurer's clock
0.4 s ahead, 2 % of the samples dropped, a frozen run and a tracking-loss
gap) is written as a ROS 2 bag (mcap) with rosbags' writer: each message's
bytes from one rosbags-serialized template with its stamps and positions
set (the first messages are checked against rosbags' deserializer). Then,
each in a fresh process, timed with its peak RSS (``VmHWM``):

- the floor: every raw message of the bag read by rosbags' ``AnyReader`` (no decoding);
- ``optcal extract``: read, decode, clean, find and average the plateaus, align the clocks
  (the calibration on the plateaus included), write measurements.csv and extract.json.

Target (issue 25): one hour (limb 500 Hz, measurer 1 kHz) in <= 60 s and <= 2 GB.

Run: ``.venv/bin/python benchmarks/extract.py [--minutes 60] [--bag DIR]`` (pin BLAS threads:
``OPENBLAS_NUM_THREADS=1``; ``--bag`` keeps the recording, and reuses it when it exists).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.app.setup_loading import load_setup  # noqa: E402
from optcal.recording.message_layout import message_layout  # noqa: E402
from optcal.synthetic.simulation import load_truth  # noqa: E402
from tests.recording_session import JOINTS_TOPIC, LBR_NAMES, LIMB_TOPIC, motion, simulate_session  # noqa: E402

SETUP = ROOT / "examples" / "setup.toml"
TRUTH = ROOT / "examples" / "truth.toml"
EPOCH_S = 1_700_000_000
CHUNK_S = 20.0  # seconds of recording serialized at a time

_FLOOR = r"""
import json, sys, time
from pathlib import Path
t0 = time.perf_counter()
from rosbags.highlevel import AnyReader
n = size = 0
with AnyReader([Path(sys.argv[1])]) as reader:
    for _, _, raw in reader.readers[0].messages():  # the bag file's own reader, as optcal reads one bag
        n += 1
        size += len(raw)
hwm = next(int(ln.split()[1]) for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
print(json.dumps({"seconds": time.perf_counter() - t0, "peak_rss_mb": hwm / 1024, "messages": n, "bytes": size}))
"""

_EXTRACT = r"""
import json, sys, time
t0 = time.perf_counter()
import optcal
job = optcal.extract(sys.argv[1], [sys.argv[2]])
job.write(sys.argv[3])
seconds = time.perf_counter() - t0
ex = job.extraction
hwm = next(int(ln.split()[1]) for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
print(json.dumps({
    "seconds": seconds, "peak_rss_mb": hwm / 1024, "plateaus": len(ex.plateaus), "kept": len(ex.kept),
    "offset_s": ex.clock.offset_s, "std_s": ex.clock.std_s, "method": ex.clock.method,
    "q_kept": [p.q_rad.tolist() for p in ex.kept],
}))
"""


def _poses(setup, truth, minutes: float, seed: int = 0) -> np.ndarray:
    """Random poses about a pose the iiwa follows for ``minutes`` of session, each move
    followed by the iiwa on one branch (checked at 20 Hz; an unreachable pose is drawn again)."""
    rng = np.random.default_rng(seed)
    centre = np.deg2rad([28.0, 23.0, 28.0, 2.0, -43.0, 23.0])  # a pose the iiwa follows about (tests/test_extract.py)
    n = int(minutes * 60 / 5.5) + 2  # a 5 s dwell and about a second of move each; trimmed below
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    q = np.clip(centre + np.deg2rad(rng.uniform(-15, 15, (n, 6))), lo, hi)
    q[0] = centre
    for _ in range(20):
        try:
            simulate_session(setup, truth, q, measurer="joints", measurer_hz=20.0, dwell_s=5.0, faults=False)
            _, dwells, _ = motion(q, 5.0, np.deg2rad(60.0))
            return q[: max(2, int(np.searchsorted(dwells[:, 1], minutes * 60, "right")))]  # a prefix: as followable
        except AssertionError:  # some move leaves the branch: redraw the poses of the bad half
            bad = _first_bad(setup, truth, q)
            q[bad] = np.clip(centre + np.deg2rad(rng.uniform(-15, 15, 6)), lo, hi)
    raise RuntimeError("no followable session drawn")


def _first_bad(setup, truth, q) -> int:
    lo, hi = 1, q.shape[0]
    while hi - lo > 1:  # the shortest prefix the iiwa cannot follow
        mid = (lo + hi) // 2
        try:
            simulate_session(setup, truth, q[: mid + 1], measurer="joints", measurer_hz=20.0, dwell_s=5.0, faults=False)
            lo = mid
        except AssertionError:
            hi = mid
    return hi


def _template(ts, names) -> tuple[np.ndarray, object]:
    JS = ts.types["sensor_msgs/msg/JointState"]
    H, T = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    msg = JS(header=H(stamp=T(sec=0, nanosec=0), frame_id=""), name=list(names), position=np.zeros(len(names)),
             velocity=np.zeros(0), effort=np.zeros(0))
    raw = bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    return np.frombuffer(raw, np.uint8), message_layout(raw, "joint_state", False).records[0]


def _rows(template, rec, stamp_s: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, size) serialized JointStates: the template with each message's stamp and positions."""
    ns = np.round((stamp_s + EPOCH_S) * 1e9).astype(np.int64)
    rows = np.tile(template, (stamp_s.size, 1))
    rows[:, rec.sec : rec.sec + 4] = (ns // 1_000_000_000).astype("<i4").view(np.uint8).reshape(-1, 4)
    rows[:, rec.nsec : rec.nsec + 4] = (ns % 1_000_000_000).astype("<u4").view(np.uint8).reshape(-1, 4)
    rows[:, rec.values : rec.values + 8 * rec.count] = np.ascontiguousarray(q, "<f8").view(np.uint8).reshape(stamp_s.size, -1)
    return rows


def _write(session, path: Path) -> int:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    streams = [
        (LIMB_TOPIC, session.limb_t, session.limb_q, session.limb_names, 0.002),
        (JOINTS_TOPIC, session.meas_t, session.meas_a, LBR_NAMES, 0.001),
    ]
    end = max(s[1][-1] for s in streams)
    n = 0
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = [writer.add_connection(topic, "sensor_msgs/msg/JointState", typestore=ts) for topic, *_ in streams]
        tmpl = [_template(ts, names) for *_, names, _ in streams]
        for a in np.arange(0.0, end + CHUNK_S, CHUNK_S):
            parts = []
            for k, (_, t, q, _, latency) in enumerate(streams):
                sel = (t >= a) & (t < a + CHUNK_S)
                if not sel.any():
                    continue
                rows = _rows(*tmpl[k], t[sel], q[sel])
                parts += [(r, k, row) for r, row in zip(np.round((t[sel] + latency + EPOCH_S) * 1e9).astype(np.int64), rows, strict=True)]
            parts.sort(key=lambda x: x[0])
            if n == 0:  # the template's bytes are rosbags' own: read back with its deserializer
                for _, k, row in parts[:5]:
                    msg = ts.deserialize_cdr(row.tobytes(), "sensor_msgs/msg/JointState")
                    assert list(msg.name) == list(streams[k][3])
            for stamp, k, row in parts:
                writer.write(conns[k], int(stamp), row.tobytes())
            n += len(parts)
    return n


def _child(code: str, *args) -> dict:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, env=env, cwd=ROOT)
    if done.returncode:
        raise RuntimeError(done.stderr[-2000:])
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="length of the recording (default 60)")
    ap.add_argument("--bag", type=Path, help="write the recording here and keep it; an existing one is reused")
    args = ap.parse_args(argv)
    setup = load_setup(SETUP)
    truth = load_truth(TRUTH, setup)
    t0 = time.perf_counter()
    q = _poses(setup, truth, args.minutes)
    with tempfile.TemporaryDirectory() as tmp:
        bag = args.bag or Path(tmp) / "session"
        if not bag.exists():
            session = simulate_session(setup, truth, q, measurer="joints", measurer_hz=1000.0, limb_hz=500.0, dwell_s=5.0)
            session.duplicates, session.swaps = [], []  # the fast writer writes each sample once, in order
            n = _write(session, bag)
            print(
                f"recording: {session.limb_t[-1] / 60:.1f} min, {q.shape[0]} poses, {n} messages "
                f"(limb {session.limb_t.size} at 500 Hz, iiwa {session.meas_t.size} at 1 kHz), "
                f"simulated and written in {time.perf_counter() - t0:.0f} s"
            )
            del session
        print(f"mcap: {sum(f.stat().st_size for f in bag.iterdir()) / 1e6:.0f} MB")
        floor = _child(_FLOOR, bag)
        run = _child(_EXTRACT, SETUP, bag, Path(tmp) / "out")
    print(f"messages: {floor['messages']}")
    found = sum(np.abs(np.array(run["q_kept"]) - p).max(axis=1).min() < np.deg2rad(2) for p in q) if run["q_kept"] else 0
    print(f"{'':24} {'seconds':>8} {'peak RSS MB':>12}")
    print(f"{'floor: read the bag':24} {floor['seconds']:>8.1f} {floor['peak_rss_mb']:>12.0f}")
    print(f"{'optcal extract':24} {run['seconds']:>8.1f} {run['peak_rss_mb']:>12.0f}   ({run['seconds'] / floor['seconds']:.2f}x the floor)")
    std = "-" if run["std_s"] is None else f"{run['std_s'] * 1e6:.2g} µs"
    print(
        f"plateaus: {run['kept']} kept of {run['plateaus']}, {found} of {q.shape[0]} poses found; clock offset "
        f"{run['offset_s']:.6f} s (truth 0.4: {abs(run['offset_s'] - 0.4) * 1e6:.2g} µs off, std {std}; {run['method']})"
    )
    print("target: <= 60 s and <= 2048 MB for 60 minutes")


if __name__ == "__main__":
    main()
