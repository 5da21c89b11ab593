"""The output directory: one record per point, written atomically as the point completes.

    OUT/sweep.json          the sweep that produced the results (and its fingerprint)
    OUT/points/p0007.json   id, parameters, start values, status, message, FMU log, elapsed, pid
    OUT/points/p0007.npz    time and every output as float64 (points with status "ok")
    OUT/runs.jsonl          one line per run start/end and per point computed, with the run number
    OUT/summary.csv, summary.md, charts/*.svg    written at the end (report.py)

A point counts as done when its .json exists (the .npz is written first), so a sweep that is
killed at any moment resumes with exactly the points whose record is missing."""
import json
import os
import time

import numpy as np

from .spec import SweepError


def _atomic(path, write):
    tmp = f"{path}.tmp{os.getpid()}"
    write(tmp)
    os.replace(tmp, path)


def write_json(path, obj):
    def w(tmp):
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=1)
            f.flush()
            os.fsync(f.fileno())
    _atomic(path, w)


class Store:
    def __init__(self, out, spec, fmu_sha256):
        self.out = os.path.abspath(out)
        self.spec = spec
        self.points_dir = os.path.join(self.out, "points")
        self.fp = spec.fingerprint(fmu_sha256)
        os.makedirs(self.points_dir, exist_ok=True)
        meta = os.path.join(self.out, "sweep.json")
        mine = {"fingerprint": self.fp, "fmu": spec.fmu, "fmu_sha256": fmu_sha256,
                "sweep_file": os.path.abspath(spec.path), "sweep": spec.canonical()}
        if os.path.exists(meta):
            try:
                with open(meta) as f:
                    theirs = json.load(f)
            except (OSError, ValueError) as e:
                raise SweepError(f"{meta}: unreadable ({e}); delete the directory to start afresh") from None
            if theirs.get("fingerprint") != self.fp:
                why = "another FMU" if theirs.get("sweep") == mine["sweep"] else "another sweep"
                raise SweepError(f"{self.out} holds the results of {why} (fingerprint {theirs.get('fingerprint')}, "
                                 f"this sweep {self.fp}); choose another --out or delete it")
        else:
            write_json(meta, mine)

    def _base(self, pid):
        return os.path.join(self.points_dir, f"p{pid:04d}")

    def record(self, pid):
        try:
            with open(self._base(pid) + ".json") as f:
                return json.load(f)
        except FileNotFoundError:
            return None

    def series(self, pid):
        with np.load(self._base(pid) + ".npz") as z:
            return {k: z[k] for k in z.files}

    def write(self, params, rec, run_no):
        pid = rec["id"]
        base = self._base(pid)
        if rec["status"] == "ok":
            arrays = {"time": rec["time"], **rec["values"]}
            _atomic(base + ".npz", lambda tmp: _savez(tmp, arrays))
        meta = {k: v for k, v in rec.items() if k not in ("time", "values")}
        meta["params"] = params
        meta["start_values"] = self.spec.start_values(params)
        meta["run"] = run_no
        if rec["status"] == "ok":
            meta["final"] = {n: float(rec["values"][n][-1]) for n in self.spec.outputs}
        write_json(base + ".json", meta)
        self.log({"event": "point", "run": run_no, "id": pid, "status": rec["status"],
                  "elapsed": rec.get("elapsed"), "pid": rec.get("pid"), "host": rec.get("host")})

    def log(self, entry):
        entry = dict(entry, t=time.time())
        with open(os.path.join(self.out, "runs.jsonl"), "a") as f:
            f.write(json.dumps(entry) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def runs(self):
        try:
            with open(os.path.join(self.out, "runs.jsonl")) as f:
                lines = f.read().splitlines()
        except FileNotFoundError:
            return []
        out = []
        for line in lines:
            try:
                out.append(json.loads(line))
            except ValueError:
                pass      # a line cut by a kill
        return out


def _savez(tmp, arrays):
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
