"""python -m rkdms_sweep.compare DIR_A DIR_B: are two result directories of one sweep bitwise
equal (same points, same status, identical float64 arrays)? Exit 0 if so, 1 if not."""
import json
import os
import sys

import numpy as np


def load_dir(d):
    res = {}
    pts = os.path.join(d, "points")
    for name in sorted(os.listdir(pts)):
        if name.endswith(".json") and name.startswith("p"):
            with open(os.path.join(pts, name)) as f:
                rec = json.load(f)
            arrays = None
            if rec["status"] == "ok":
                with np.load(os.path.join(pts, name[:-5] + ".npz")) as z:
                    arrays = {k: z[k] for k in z.files}
            res[rec["id"]] = (rec["status"], rec.get("message", ""), arrays)
    return res


def differences(a, b):
    """Lists the differences between two loaded directories (empty: bitwise equal)."""
    diffs = []
    if set(a) != set(b):
        diffs.append(f"points differ: only in A {sorted(set(a) - set(b))}, only in B {sorted(set(b) - set(a))}")
    for pid in sorted(set(a) & set(b)):
        (sa, ma, xa), (sb, mb, xb) = a[pid], b[pid]
        if sa != sb or (sa != "ok" and ma != mb):
            diffs.append(f"point {pid}: {sa} {ma!r} vs {sb} {mb!r}")
        elif sa == "ok":
            if set(xa) != set(xb):
                diffs.append(f"point {pid}: arrays {sorted(xa)} vs {sorted(xb)}")
            for k in sorted(set(xa) & set(xb)):
                if xa[k].dtype != xb[k].dtype or not np.array_equal(xa[k], xb[k]):
                    diffs.append(f"point {pid}: {k} differs (max |diff| {np.max(np.abs(xa[k] - xb[k])) if xa[k].shape == xb[k].shape else 'shape'})")
    return diffs


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    a, b = load_dir(argv[0]), load_dir(argv[1])
    d = differences(a, b)
    for line in d:
        print(line)
    if not d:
        print(f"bitwise equal: {len(a)} points ({sum(1 for s, _, _ in a.values() if s == 'ok')} ok)")
    return 1 if d else 0


if __name__ == "__main__":
    sys.exit(main())
