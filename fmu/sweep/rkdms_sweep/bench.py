"""python -m rkdms_sweep.bench SWEEP_FILE [--workers 2] [--out DIR]: runs the sweep twice from
scratch, the points one after another in this process (--serial) and on a LocalCluster of N worker
processes, checks that the two are bitwise equal and prints both wall times (cluster start-up
included), the CPU time of each run and how many cores other processes used meanwhile."""
import argparse
import os
import shutil
import sys
import tempfile
import time

from . import cli, compare
from .cpu import Meter
from .spec import SweepError, load


def _cores(m):
    return "?" if m.foreign_cores is None else f"{m.foreign_cores:.2f}"


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m rkdms_sweep.bench")
    ap.add_argument("sweep")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--fmu")
    ap.add_argument("--out", help="keep the two result directories here (default: a temporary directory)")
    a = ap.parse_args(argv)
    try:
        spec = load(a.sweep, a.fmu)
    except SweepError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    root = a.out or tempfile.mkdtemp(prefix="rkdms_sweep_bench_")
    for d in ("serial", "cluster"):
        shutil.rmtree(os.path.join(root, d), ignore_errors=True)
    quiet = lambda *x: None  # noqa: E731
    t = time.perf_counter()
    with Meter() as ms:
        _, _, wall_s = cli.run(spec, os.path.join(root, "serial"), serial=True, echo=quiet)
    with Meter() as mp:
        _, _, wall_p = cli.run(spec, os.path.join(root, "cluster"), workers=a.workers, echo=quiet)
    diffs = compare.differences(compare.load_dir(os.path.join(root, "serial")), compare.load_dir(os.path.join(root, "cluster")))
    n = len(spec.points)
    print(f"{n} points: serial {wall_s:.2f} s, LocalCluster({a.workers} processes) {wall_p:.2f} s wall "
          f"(speed-up {wall_s / wall_p:.2f}); CPU used by this sweep {ms.own:.1f} s / {mp.own:.1f} s, "
          f"by other processes {_cores(ms)} / {_cores(mp)} cores on average; "
          + ("bitwise equal" if not diffs else f"NOT EQUAL: {diffs[:3]}"))
    print(f"total {time.perf_counter() - t:.1f} s; results in {root}")
    if not a.out:
        shutil.rmtree(root, ignore_errors=True)
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
