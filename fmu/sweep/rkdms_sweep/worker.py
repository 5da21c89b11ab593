"""One sweep point: an fmpy simulation of the FMU with the point's start values.

This module is self-contained (only the standard library, numpy and fmpy): the client pickles it
by value (cloudpickle.register_pickle_by_value), so the Dask workers of a cluster need fmpy and
numpy but not this package. The FMU travels as bytes (scattered once per worker) and each worker
process extracts it once into a cache directory named by its SHA-256.

A point never raises: a failure (an initialization error for an invalid value, a discarded step,
a solver error, anything else) comes back as a record with status "failed" and the FMU's log
messages, so that the sweep goes on.
"""
import hashlib
import os
import tempfile
import time
import zipfile
import io



def _state():
    """Per-process state, kept outside this module's globals (which travel with the pickled task):
    extracted: sha256 -> directory; keep: the last instance's fmpy callbacks (fmpy keeps one
    process-global logger proxy pointing at them)."""
    import sys
    st = getattr(sys, "_rkdms_sweep_state", None)
    if st is None:
        st = sys._rkdms_sweep_state = {"extracted": {}, "keep": []}
    return st


def _unzipdir(fmu):
    """fmu is a path (str) or the FMU's bytes; returns an extracted directory (cached)."""
    if isinstance(fmu, str):
        with open(fmu, "rb") as f:
            fmu = f.read()
    digest = hashlib.sha256(fmu).hexdigest()
    d = _state()["extracted"].get(digest)
    if d is not None and os.path.isfile(os.path.join(d, "modelDescription.xml")):
        return d
    root = os.path.join(tempfile.gettempdir(), f"rkdms_sweep_fmu_{os.getuid()}", digest[:16])
    if not os.path.isfile(os.path.join(root, "modelDescription.xml")):
        tmp = f"{root}.tmp{os.getpid()}"
        with zipfile.ZipFile(io.BytesIO(fmu)) as z:
            z.extractall(tmp)
        try:
            os.makedirs(os.path.dirname(root), exist_ok=True)
            os.rename(tmp, root)      # atomic; another process may have won the race
        except OSError:
            import shutil
            shutil.rmtree(tmp, ignore_errors=True)
    _state()["extracted"][digest] = root
    return root


def run_point(fmu, point_id, start_values, outputs, start_time, stop_time, step):
    """Simulate one point. Returns a dict: id, status ("ok" or "failed"), message, log (FMU
    messages), elapsed (s), host/pid, and for "ok" time and the outputs (float64 numpy arrays)."""
    import numpy as np
    from fmpy import read_model_description, simulate_fmu
    from fmpy.simulation import instantiate_fmu

    t0 = time.perf_counter()
    log = []

    def logger(component, instance, status, category, message):
        m = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        c = category.decode(errors="replace") if isinstance(category, bytes) else str(category)
        log.append(f"[{c}] {m}")

    rec = {"id": point_id, "host": os.uname().nodename, "pid": os.getpid(), "log": log}
    fmu_inst = None
    try:
        d = _unzipdir(fmu)
        md = read_model_description(d)
        fmu_inst = instantiate_fmu(d, md, "CoSimulation", False, False, logger, None, None, False, False, None, False)
        _state()["keep"][:] = [fmu_inst.callbacks, logger]
        res = simulate_fmu(d, model_description=md, fmu_instance=fmu_inst, start_time=start_time,
                           stop_time=stop_time, output_interval=step, start_values=dict(start_values),
                           output=list(outputs), validate=False)
        t = np.ascontiguousarray(res["time"], dtype=np.float64)
        if len(t) == 0 or not t[-1] >= stop_time - 1e-9 * max(1.0, abs(stop_time)):
            reached = float(t[-1]) if len(t) else start_time
            msgs = [m for m in log if "Discard" in m or "Error" in m or "Warning" in m]
            raise RuntimeError(f"the FMU stopped at t = {reached!r} before stop_time = {stop_time!r} "
                               f"(fmi2Discard)" + (": " + " | ".join(msgs) if msgs else ""))
        rec.update(status="ok", message="", time=t,
                   values={n: np.ascontiguousarray(res[n], dtype=np.float64) for n in outputs})
    except BaseException as e:  # noqa: BLE001 -- a point must not end the sweep
        if isinstance(e, KeyboardInterrupt):
            raise
        msg = str(e) or type(e).__name__
        fmu_msgs = [m for m in log if m.startswith("[logStatusError]") or m.startswith("[logStatusDiscard]")]
        if fmu_msgs and not any(fm.split("] ", 1)[-1] in msg for fm in fmu_msgs):
            msg = " | ".join(fm.split("] ", 1)[-1] for fm in fmu_msgs) + f" ({msg})"
        rec.update(status="failed", message=msg)
    finally:
        if fmu_inst is not None:
            try:
                fmu_inst.freeInstance()
            except Exception:  # noqa: BLE001
                pass
    rec["elapsed"] = time.perf_counter() - t0
    return rec
