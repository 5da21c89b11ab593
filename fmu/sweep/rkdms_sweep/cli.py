"""python -m rkdms_sweep SWEEP_FILE --out DIR [--scheduler ADDR | --workers N | --serial]

Runs one fmpy simulation of the FMU per point of the sweep, scheduled by Dask (distributed): on a
LocalCluster of N worker processes (one thread each) by default, or on the scheduler at ADDR.
Each point's result is written as it completes; running the same command again computes only the
points that have no record yet. Writes a summary table and charts at the end."""
import argparse
import hashlib
import logging
import os
import signal
import sys
import time
import types

from . import report, worker
from .spec import SweepError, load
from .store import Store


def _point_args(spec, fmu, pid, params):
    return (fmu, pid, spec.start_values(params), spec.outputs, spec.start_time, spec.stop_time, spec.step)


def _by_value(f):
    """A copy of f that plain pickle cannot find by name, so that distributed falls back to
    cloudpickle, which sends it by value (its module is registered for that): the scheduler, which
    unpickles the task graph, and the workers then need neither this package nor its path."""
    g = types.FunctionType(f.__code__, f.__globals__, f.__name__, f.__defaults__, f.__closure__)
    g.__qualname__, g.__module__, g.__doc__ = f.__qualname__, f.__module__, f.__doc__
    return g


def _failed(pid, msg):
    return {"id": pid, "status": "failed", "message": msg, "log": [], "elapsed": None, "pid": None, "host": None}


def run(spec, out, scheduler=None, workers=2, serial=False, retry_failed=False, echo=print):
    """Runs the missing points of spec into out; returns (store, list of ids computed now)."""
    with open(spec.fmu, "rb") as f:
        fmu_bytes = f.read()
    store = Store(out, spec, hashlib.sha256(fmu_bytes).hexdigest())
    todo = []
    for pid, params in spec.points:
        r = store.record(pid)
        if r is None or (retry_failed and r.get("status") != "ok"):
            todo.append((pid, params))
    run_no = 1 + sum(1 for e in store.runs() if e.get("event") == "start")
    where = "serial (this process)" if serial else (scheduler or f"LocalCluster of {workers} processes")
    echo(f"{len(spec.points)} points, {len(spec.points) - len(todo)} already done, {len(todo)} to run on {where}")
    store.log({"event": "start", "run": run_no, "todo": [p for p, _ in todo], "where": where})
    t0 = time.perf_counter()
    params_of = dict(todo)
    done = 0

    def finish(rec):
        nonlocal done
        done += 1
        store.write(params_of[rec["id"]], rec, run_no)
        tail = "" if rec["status"] == "ok" else f": {rec['message']}"
        el = rec.get("elapsed")
        el = f"{el:.2f} s" if el is not None else "-"
        echo(f"[{done}/{len(todo)}] point {rec['id']} {params_of[rec['id']]} {rec['status']} ({el}){tail}")

    if todo and serial:
        for pid, params in todo:
            finish(worker.run_point(*_point_args(spec, fmu_bytes, pid, params)))
    elif todo:
        import cloudpickle
        from distributed import Client, LocalCluster, as_completed
        # The workers need fmpy and numpy, not this package: the task goes by value.
        cloudpickle.register_pickle_by_value(worker)
        task = _by_value(worker.run_point)
        cluster = None
        try:
            if scheduler:
                try:
                    client = Client(scheduler, timeout="20s")
                except (OSError, TimeoutError, ValueError) as e:
                    raise SweepError(f"--scheduler {scheduler}: cannot connect: {e}") from None
            else:
                # One core per worker process: the FMU's own (rayon) threads are held to one too,
                # unless the caller chose otherwise; the outputs do not depend on it (bitwise).
                env = {"RAYON_NUM_THREADS": os.environ.get("RAYON_NUM_THREADS", "1")}
                # Ctrl-C reaches the whole process group: the workers ignore it (SIG_IGN is inherited
                # by the spawned processes) and are closed by this process, which handles it.
                old = signal.signal(signal.SIGINT, signal.SIG_IGN)
                try:
                    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.ERROR, env=env)
                finally:
                    signal.signal(signal.SIGINT, old)
                client = Client(cluster)
            with client:
                if not client.scheduler_info().get("workers"):
                    client.wait_for_workers(1, timeout=60)
                echo(f"cluster ready after {time.perf_counter() - t0:.2f} s: "
                     f"{len(client.scheduler_info().get('workers', {}))} workers")
                fmu_future = client.scatter(fmu_bytes, broadcast=True, hash=True)
                futures = {}
                for pid, params in todo:
                    f = client.submit(task, *_point_args(spec, fmu_future, pid, params),
                                      key=f"rkdms-point-{store.fp}-{pid}", pure=False, retries=0)
                    futures[f] = pid
                for f in as_completed(futures):
                    try:
                        rec = f.result()
                    except Exception as e:  # noqa: BLE001 -- e.g. KilledWorker: the worker died on this point
                        rec = _failed(futures[f], f"the task failed on the cluster: {type(e).__name__}: {e}")
                    finish(rec)
                    f.release()
        finally:
            if cluster is not None:
                cluster.close()
    wall = time.perf_counter() - t0
    store.log({"event": "end", "run": run_no, "computed": done, "wall": wall, "where": where})
    echo(f"{done} points computed in {wall:.2f} s wall")
    return store, [p for p, _ in todo], wall


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m rkdms_sweep", description=__doc__.split("\n\n")[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweep", help="sweep file (.json or .toml)")
    ap.add_argument("--out", required=True, help="output directory (created; an existing one is resumed)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786")
    g.add_argument("--workers", type=int, default=None, help="worker processes of the LocalCluster (default 2)")
    g.add_argument("--serial", action="store_true", help="no Dask: the points one after another in this process")
    ap.add_argument("--fmu", help="the FMU (overrides the sweep file's 'fmu' and RKDMS_FMU)")
    ap.add_argument("--retry-failed", action="store_true", help="run the points recorded as failed again")
    ap.add_argument("--no-report", action="store_true", help="skip the summary table and charts")
    ap.add_argument("-q", "--quiet", action="store_true", help="print only the final line")
    a = ap.parse_args(argv)
    if a.workers is not None and a.workers < 1:
        ap.error(f"--workers: expected at least 1, got {a.workers}")
    echo = (lambda *x: None) if a.quiet else (lambda *x: print(*x, flush=True))
    try:
        spec = load(a.sweep, a.fmu)
        store, _, _ = run(spec, a.out, scheduler=a.scheduler, workers=a.workers or 2, serial=a.serial,
                          retry_failed=a.retry_failed, echo=echo)
        if not a.no_report:
            summary = report.write(spec, store)
            ok = sum(1 for r in summary if r["status"] == "ok")
            print(f"{ok} of {len(summary)} points ok; summary: {os.path.join(store.out, 'summary.csv')}, "
                  f"charts: {os.path.join(store.out, 'charts')}", flush=True)
    except SweepError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: the points written so far are kept; run the same command again to resume",
              file=sys.stderr)
        return 130
    return 0
