"""Parameter sweeps of the FMU on Dask (fmu/sweep, issue 17): the acceptance sweep (4 x 4,
thickness x Young's modulus, 0.2 s, the default mesh) on a LocalCluster of 2 worker processes is
bitwise the serial run (wall times printed, measured by rkdms_sweep.bench); the same sweep on a coarser mesh against a scheduler and two
workers started as separate processes; kill and resume; a failing point; bad sweep files."""
import json
import os
import signal
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SWEEP_DIR = os.path.join(ROOT, "fmu", "sweep")
sys.path.insert(0, SWEEP_DIR)

from rkdms_sweep import cli, compare, load  # noqa: E402
from rkdms_sweep.cpu import Meter  # noqa: E402

pytest.importorskip("distributed")

THICKNESS = [0.006, 0.009, 0.012, 0.015]
YOUNG = [3e7, 7e7, 1.1e8, 1.5e8]
OUTS = ["D.x", "D.z", "v_D.z", "U_strain", "E_total"]
ENV = dict(os.environ, PYTHONPATH=SWEEP_DIR)


def sweep_file(tmp, fmu, name, **kw):
    d = {"fmu": fmu, "parameters": {"thickness": THICKNESS, "young": YOUNG}, "outputs": OUTS,
         "stop_time": 0.2, "step": 0.01}
    d.update(kw)
    p = os.path.join(tmp, name)
    with open(p, "w") as f:
        json.dump(d, f)
    return p


def quiet(*a):
    pass


def records(out):
    return {pid: (s, m, x) for pid, (s, m, x) in compare.load_dir(out).items()}


def cli_run(args, **kw):
    return subprocess.run([sys.executable, "-m", "rkdms_sweep", *args], env=ENV, capture_output=True,
                          text=True, **kw)


# ------------------------------------------------------------------ the acceptance sweep

@pytest.fixture(scope="module")
def acceptance(fmu_path, tmp_path_factory):
    """The 4 x 4 sweep at the default mesh (n = 4) to 0.2 s: serial in this process, then on a
    LocalCluster of 2 worker processes (one thread each)."""
    tmp = str(tmp_path_factory.mktemp("acceptance"))
    spec = load(sweep_file(tmp, fmu_path, "sweep.json"))
    with Meter() as ms:
        _, ran_s, wall_s = cli.run(spec, os.path.join(tmp, "serial"), serial=True, echo=quiet)
    with Meter() as mp:
        store, ran_p, wall_p = cli.run(spec, os.path.join(tmp, "cluster"), workers=2, echo=quiet)
    foreign = max(m.foreign_cores or 0.0 for m in (ms, mp))
    print(f"\nacceptance sweep 4x4, n = 4, 0.2 s: serial {wall_s:.2f} s, LocalCluster(2 processes) {wall_p:.2f} s wall; "
          f"other processes used {ms.foreign_cores} / {mp.foreign_cores} cores meanwhile")
    assert ran_s == ran_p == list(range(16))
    return spec, store, os.path.join(tmp, "serial"), os.path.join(tmp, "cluster"), wall_s, wall_p, foreign


def test_localcluster_is_bitwise_the_serial_run(acceptance):
    spec, store, ser, par, wall_s, wall_p, foreign = acceptance
    a, b = compare.load_dir(ser), compare.load_dir(par)
    assert sorted(a) == list(range(16))
    assert all(s == "ok" for s, _, _ in a.values()), {k: v[1] for k, v in a.items() if v[0] != "ok"}
    assert compare.differences(a, b) == []
    for pid in a:   # exact float64 equality of every array, stated once more without the helper
        for k in ["time", *OUTS]:
            assert a[pid][2][k].dtype.name == "float64" and (a[pid][2][k] == b[pid][2][k]).all()
            assert len(a[pid][2][k]) == 21
    # The points differ from one another (the parameters reached the FMU).
    finals = {float(a[p][2]["U_strain"][-1]) for p in a}
    assert len(finals) == 16
    # Every point ran on a worker process other than this one, and both workers took part.
    pids = {store.record(p)["pid"] for p in range(16)}
    assert os.getpid() not in pids and len(pids) == 2
    # Wall times are printed by the fixture and measured by `python -m rkdms_sweep.bench`; tests
    # never assert on them (the machine is shared).


def test_summary_table_and_charts(acceptance):
    spec, store, _, par, *_ = acceptance
    from rkdms_sweep import report
    rows = report.write(spec, store)
    assert len(rows) == 16 and all(r["status"] == "ok" for r in rows)
    with open(os.path.join(par, "summary.csv")) as f:
        lines = f.read().splitlines()
    assert lines[0].startswith("id,thickness,young,status,elapsed_s,D.x,D.x.min,D.x.max")
    assert len(lines) == 17
    # Exact values in the table: the final D.z of point 5 as written by the worker.
    z = compare.load_dir(par)[5][2]["D.z"][-1]
    assert repr(float(z)) in lines[6]
    charts = sorted(os.listdir(os.path.join(par, "charts")))
    for o in ("D_x", "D_z", "v_D_z", "U_strain", "E_total"):
        assert {f"{o}_vs_thickness.svg", f"{o}_vs_young.svg", f"{o}_heatmap.svg"} <= set(charts)
    for c in charts:
        ET.parse(os.path.join(par, "charts", c))   # well-formed SVG
    with open(os.path.join(par, "summary.md")) as f:
        assert f.readline().strip() == "# Sweep summary: 16 of 16 points ok"


# ------------------------------------------------------------------ coarse sweeps (n = 2, 0.05 s)
# The same 4 x 4 grid on a coarser mesh and a shorter time, to keep the suite fast: what these
# tests check (processes started by hand, kill and resume) does not depend on the mesh.

COARSE = {"fixed": {"mesh_level": 2}, "stop_time": 0.05}


@pytest.fixture(scope="module")
def coarse_serial(fmu_path, tmp_path_factory):
    tmp = str(tmp_path_factory.mktemp("coarse"))
    path = sweep_file(tmp, fmu_path, "coarse.json", **COARSE)
    out = os.path.join(tmp, "serial")
    cli.run(load(path), out, serial=True, echo=quiet)
    return path, out


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """A scheduler and two workers started as separate processes on localhost, the way a cluster
    is used (`dask scheduler`, `dask worker tcp://127.0.0.1:PORT`); stopped at the end. The
    workers get no PYTHONPATH to fmu/sweep: the task travels by value, as on a cluster where only
    fmpy and numpy are installed."""
    tmp = tmp_path_factory.mktemp("dask")
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    wenv = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    wenv["RAYON_NUM_THREADS"] = "1"
    logs = [open(tmp / f"{n}.log", "w") for n in ("scheduler", "worker1", "worker2")]
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=logs[0], stderr=subprocess.STDOUT, env=wenv, cwd=tmp)]
    try:
        for i in (1, 2):
            procs.append(subprocess.Popen([sys.executable, "-m", "dask", "worker", addr, "--nthreads", "1",
                                           "--nworkers", "1", "--no-dashboard", "--name", f"w{i}"],
                                          stdout=logs[i], stderr=subprocess.STDOUT, env=wenv, cwd=tmp))
        from distributed import Client
        with Client(addr, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
            worker_pids = set(c.run(os.getpid).values())
        yield addr, worker_pids
    finally:
        _stop(procs[::-1])
        for f in logs:
            f.close()
    assert all(p.returncode is not None for p in procs)


def test_external_scheduler_and_workers_give_the_same_results(coarse_serial, dask_cluster, tmp_path):
    path, ref = coarse_serial
    addr, worker_pids = dask_cluster
    out = str(tmp_path / "ext")
    r = cli_run([path, "--out", out, "--scheduler", addr], timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "16 of 16 points ok" in r.stdout
    assert compare.differences(compare.load_dir(ref), compare.load_dir(out)) == []
    ran_on = {json.load(open(os.path.join(out, "points", f"p{i:04d}.json")))["pid"] for i in range(16)}
    assert ran_on == worker_pids, (ran_on, worker_pids)


def test_killed_sweep_resumes_with_only_the_missing_points(coarse_serial, dask_cluster, tmp_path):
    """Killed: the client and its LocalCluster; resumed: on the external cluster (any scheduler
    will do: what is done is what the output directory holds)."""
    path, ref = coarse_serial
    out = str(tmp_path / "killed")
    p = subprocess.Popen([sys.executable, "-m", "rkdms_sweep", path, "--out", out, "--workers", "2"], env=ENV,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    pts = os.path.join(out, "points")
    t0 = time.time()
    try:
        while True:
            n = len([f for f in os.listdir(pts) if f.endswith(".json")]) if os.path.isdir(pts) else 0
            if n >= 8:   # half-way
                break
            assert p.poll() is None, "the sweep ended before it could be killed"
            assert time.time() - t0 < 120, "no points written"
            time.sleep(0.02)
    finally:
        os.killpg(p.pid, signal.SIGKILL)   # the client and its LocalCluster (one process group)
        p.wait()
    first = {int(f[1:5]) for f in os.listdir(pts) if f.endswith(".json")}
    assert 8 <= len(first) < 16, first
    r = cli_run([path, "--out", out, "--scheduler", dask_cluster[0]], timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"{len(first)} already done, {16 - len(first)} to run" in r.stdout
    runs = [json.loads(line) for line in open(os.path.join(out, "runs.jsonl")) if line.strip()]
    starts = [e for e in runs if e["event"] == "start"]
    assert [e["run"] for e in starts] == [1, 2]
    assert starts[1]["todo"] == sorted(set(range(16)) - first)
    second = [e["id"] for e in runs if e["event"] == "point" and e["run"] == 2]
    assert sorted(second) == sorted(set(range(16)) - first)
    assert compare.differences(compare.load_dir(ref), compare.load_dir(out)) == []
    # A third run has nothing to do.
    _, ran, _ = cli.run(load(path), out, serial=True, echo=quiet)
    assert ran == []


# ------------------------------------------------------------------ failures and user errors

def test_invalid_thickness_is_recorded_as_failed_and_the_others_complete(fmu_path, dask_cluster, tmp_path):
    path = sweep_file(str(tmp_path), fmu_path, "bad.json", parameters={"thickness": [0.0, 0.005, 0.01], "young": [3e7, 7e7]},
                      fixed={"mesh_level": 1}, stop_time=0.05)
    out = str(tmp_path / "out")
    r = cli_run([path, "--out", out, "--scheduler", dask_cluster[0]], timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "4 of 6 points ok" in r.stdout
    recs = compare.load_dir(out)
    for pid in (0, 1):
        s, msg, _ = recs[pid]
        assert s == "failed"
        assert "fmi2SetReal: variable thickness: value 0 is out of range (0, inf)" in msg, msg
    assert all(recs[pid][0] == "ok" for pid in (2, 3, 4, 5))
    with open(os.path.join(out, "summary.csv")) as f:
        rows = f.read().splitlines()
    assert ",failed," in rows[1] and "out of range" in rows[1]
    assert "failed" in open(os.path.join(out, "charts", "D_z_heatmap.svg")).read()
    # Failed points are kept on a rerun; --retry-failed runs them again (and they fail again).
    assert cli.run(load(path), out, serial=True, echo=quiet)[1] == []
    assert cli.run(load(path), out, serial=True, retry_failed=True, echo=quiet)[1] == [0, 1]
    assert compare.load_dir(out)[1][0] == "failed"


@pytest.mark.parametrize("patch, expect", [
    ({"parameters": {"thicknes": [0.01]}}, "parameters.thicknes: the FMU has no variable 'thicknes'"),
    ({"parameters": {"thickness": [0.01, "x"]}}, "parameters.thickness[1]: expected a number, got 'x'"),
    ({"parameters": {"mesh_level": [2, 2.5]}}, "parameters.mesh_level[1]: expected an integer, got 2.5"),
    ({"parameters": {"young": {"start": 1e7, "stop": 1e8}}}, "parameters.young: a range needs 'num'"),
    ({"parameters": {"young": {"start": 1e7, "stop": 1e8, "num": 3, "scale": "cubic"}}}, "parameters.young.scale: expected 'linear' or 'log', got 'cubic'"),
    ({"outputs": ["D.z", "Q.z"]}, "outputs[1]: the FMU has no variable 'Q.z'"),
    ({"outputs": ["scene"]}, "outputs[0]: 'scene' is a String"),
    ({"stop_time": -1}, "stop_time: expected a value greater than start_time = 0.0, got -1.0"),
    ({"step": 0}, "step: expected a value > 0, got 0.0"),
    ({"stoptime": 1}, "stoptime: unknown key"),
    ({"fixed": {"thickness": 0.01}}, "fixed.thickness: also a swept parameter"),
    ({"fixed": {"D.z": 1.0}}, "fixed.D.z: 'D.z' is not a parameter or input"),
])
def test_bad_sweep_files_name_the_file_key_and_value(fmu_path, tmp_path, capsys, patch, expect):
    path = sweep_file(str(tmp_path), fmu_path, "s.json", **patch)
    assert cli.main([path, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: ") and expect in err, err
    assert not os.path.exists(tmp_path / "o")


def test_user_errors_print_no_traceback(fmu_path, tmp_path):
    bad = tmp_path / "broken.json"
    bad.write_text('{"parameters": {"thickness": [0.01]},\n "outputs": ["D.z"] "stop_time": 1}')
    r = cli_run([str(bad), "--out", str(tmp_path / "o"), "--fmu", fmu_path], timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert f"{bad}:2:" in r.stderr and "not valid JSON" in r.stderr, r.stderr
    r = cli_run([str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")], timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "none.toml: cannot read" in r.stderr, r.stderr
    # A directory of another sweep is not resumed into.
    good = sweep_file(str(tmp_path), fmu_path, "g.json", parameters={"thickness": [0.01]}, fixed={"mesh_level": 1},
                      stop_time=0.01)
    assert cli_run([good, "--out", str(tmp_path / "o"), "--serial"], timeout=60).returncode == 0
    other = sweep_file(str(tmp_path), fmu_path, "h.json", parameters={"thickness": [0.02]}, fixed={"mesh_level": 1},
                       stop_time=0.01)
    r = cli_run([other, "--out", str(tmp_path / "o"), "--serial"], timeout=60)
    assert r.returncode == 2 and "holds the results of another sweep" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_toml_sweep_file_and_ranges(fmu_path, tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(f'fmu = "{fmu_path}"\noutputs = ["D.z"]\nstop_time = 0.01\nstep = 0.01\n'
                 '[parameters]\nyoung = {{ start = 1e7, stop = 1e9, num = 3, scale = "log" }}\n'
                 'mesh_level = {{ start = 1, stop = 2, step = 1 }}\n'.replace("{{", "{").replace("}}", "}"))
    spec = load(str(p))
    assert spec.values["young"] == [1e7, 1e8, 1e9] or spec.values["young"][1] == pytest.approx(1e8)
    assert spec.values["mesh_level"] == [1, 2]
    assert [q for _, q in spec.points][:2] == [{"young": 1e7, "mesh_level": 1}, {"young": 1e7, "mesh_level": 2}]


def test_a_discarded_step_is_recorded_as_failed_with_the_fmu_message(fmu_path, tmp_path):
    # A density of 1e-9 kg/m3 leaves the iteration matrix singular: the first doStep is discarded
    # (fmi2Discard) and fmpy stops early, which the sweep records as a failure.
    path = sweep_file(str(tmp_path), fmu_path, "d.json", parameters={"density": [1e-9, 7810.0]},
                      fixed={"mesh_level": 1}, stop_time=0.05)
    out = str(tmp_path / "out")
    _, ran, _ = cli.run(load(path), out, serial=True, echo=quiet)
    assert ran == [0, 1]
    recs = compare.load_dir(out)
    s, msg, _ = recs[0]
    assert s == "failed" and "(fmi2Discard)" in msg and "[logStatusDiscard] fmi2DoStep from t = 0" in msg, msg
    assert recs[1][0] == "ok" and recs[1][2]["time"][-1] == pytest.approx(0.05)
