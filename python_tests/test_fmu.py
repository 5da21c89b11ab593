"""The FMU through real masters: fmpy (validation, simulation, state, misuse), libcosimpy and
ecos (agreement with fmpy). The model is the rigid plumbing double pendulum (see the FMU's
documentation/index.html); every tolerance is stated where it is used."""
import ctypes
import math
import os
import shutil
import stat
import subprocess
import sys
import textwrap
import threading
import zipfile

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2True
from fmpy.validation import validate_fmu

OUTS = ["A.x", "B.x", "B.z", "D.x", "D.y", "D.z", "v_D.z", "reaction_A.z", "T_kinetic", "V_gravity", "E_total"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Most tests run the rigid plumbing model (fast); the shell pendulum has its own tests below.
P = {"scene": "plumbing_pendulum.json"}


def slave(md, unzipped, name="p", guid=None, plumbing=True):
    s = FMU2Slave(guid=guid or md.guid, unzipDirectory=unzipped,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate()
    if plumbing:
        vr = [v.valueReference for v in md.modelVariables if v.name == "scene"]
        s.setString(vr, [P["scene"]])
    return s


def final(res, names=OUTS):
    return np.array([res[n][-1] for n in names])


# ------------------------------------------------------------------ archive and description

def test_validate_fmu_reports_no_problems(fmu_path):
    assert validate_fmu(fmu_path) == []


def test_zip_layout(fmu_path, md):
    with zipfile.ZipFile(fmu_path) as z:
        names = z.namelist()
        assert "modelDescription.xml" in names
        assert f"binaries/linux64/{md.coSimulation.modelIdentifier}.so" in names
        assert "resources/double_pendulum.json" in names
        assert "documentation/index.html" in names
        for i in z.infolist():
            assert i.compress_type in (0, 8), i.filename
            assert i.extract_version <= 20, i.filename
            assert "\\" not in i.filename
            assert not i.flag_bits & 1, "encrypted"
            assert not stat.S_ISLNK(i.external_attr >> 16), "symlink"


def test_exactly_34_fmi2_and_74_fmi3_exports_and_glibc_floor(unzipped, md):
    # One library serves the FMI 2.0 and the FMI 3.0 FMU: the 34 fmi2 and the 75 fmi3
    # functions, nothing else.
    so = os.path.join(unzipped, "binaries", "linux64", md.coSimulation.modelIdentifier + ".so")
    nm = subprocess.run(["nm", "-D", "--defined-only", so], capture_output=True, text=True, check=True).stdout
    text_syms = [l.split()[-1] for l in nm.splitlines() if " T " in l]
    assert len([s for s in text_syms if s.startswith("fmi2")]) == 34
    assert len([s for s in text_syms if s.startswith("fmi3")]) == 75
    assert [s for s in text_syms if not s.startswith(("fmi2", "fmi3"))] == []
    od = subprocess.run(["objdump", "-T", so], capture_output=True, text=True, check=True).stdout
    import re
    vers = sorted({tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_([0-9.]+)", od)})
    print("glibc needed:", "GLIBC_" + ".".join(map(str, vers[-1])))
    assert vers[-1] <= (2, 34)


# ------------------------------------------------------------------ simulation with fmpy

def test_step_sizes_agree_and_uneven_last_step(fmu_path):
    # Internal steps are max_step = 1 ms for every communication step below (a jittered h
    # snaps to it), so the runs share one time grid and agree to round-off.
    runs = {h: simulate_fmu(fmu_path, stop_time=0.5, output_interval=h, start_values=P, timeout=60) for h in (0.1, 0.05, 0.03)}
    for h, r in runs.items():
        assert r["time"][-1] == pytest.approx(0.5, abs=1e-12), h
    ref = final(runs[0.1])
    for h in (0.05, 0.03):  # 0.03 ends with an uneven step of 0.02
        # relative to max(1, |value|): the reaction (~1.9 kN) carries λ's round-off (dynamics.md §5)
        err = np.max(np.abs(final(runs[h]) - ref) / np.maximum(1.0, np.abs(ref)))
        print(f"h = {h}: max relative difference to h = 0.1: {err:.3g}")
        assert err < 1e-12, h
    assert runs[0.03]["steps"][-1] == 20, "last step 0.02 s = 20 internal steps"


def test_start_values_take_effect(fmu_path):
    base = simulate_fmu(fmu_path, stop_time=0.3, output_interval=0.1, start_values=P)
    r = simulate_fmu(fmu_path, stop_time=0.3, output_interval=0.1,
                     start_values={**P, "radius": 0.4, "max_step": 2e-3, "rho_inf": 0.8, "mesh_level": 1},
                     output=OUTS + ["steps"])
    assert r["steps"][-1] == 50
    # Rod length R√2 is preserved by the constraints.
    b = np.array([r["B.x"][0], 0, r["B.z"][0]])
    assert np.linalg.norm(b) == pytest.approx(0.4 * math.sqrt(2), rel=1e-12)
    assert abs(r["D.z"][-1] - base["D.z"][-1]) > 1e-5


def test_input_signal_moves_the_pivot_and_pushes_d(fmu_path):
    sig = np.array([(0.0, 0.0, 0.0), (0.2, 0.05, 0.0), (0.4, 0.05, 300.0)],
                   dtype=[("time", np.float64), ("pivot.x", np.float64), ("force_D.z", np.float64)])
    r = simulate_fmu(fmu_path, stop_time=0.4, output_interval=0.05, input=sig, start_values=P,
                     output=["A.x", "D.z", "constraint_violation"])
    # fmpy interpolates inputs linearly; A reports the pivot used in the last step.
    i = int(np.argmin(np.abs(r["time"] - 0.2)))
    assert r["A.x"][i] == pytest.approx(np.interp(r["time"][i - 1], sig["time"], sig["pivot.x"]), abs=1e-12)
    assert np.max(r["constraint_violation"]) < 1e-9
    free = simulate_fmu(fmu_path, stop_time=0.4, output_interval=0.05, start_values=P, output=["D.z"])
    assert abs(r["D.z"][-1] - free["D.z"][-1]) > 1e-4


def test_energy_is_nearly_conserved(fmu_path, md):
    # Rigid pendulum, ρ∞ = 0.9, 1 ms steps: generalized-α dissipates at O(h²);
    # the drift is measured against m g L (unit test in test_model.rs checks the order).
    r = simulate_fmu(fmu_path, stop_time=1.0, output_interval=0.01, start_values=P, output=["E_total", "T_kinetic", "V_gravity", "U_strain"])
    m = 7810 * 0.01 * math.pi * 0.25 / 2
    scale = m * 9.81 * 0.5 * math.sqrt(2)
    drift = np.max(np.abs(r["E_total"] - r["E_total"][0])) / scale
    print("max |E - E0| / (m g L) over 1 s:", drift)
    # Measured 9.3e-5: bound with a 3x margin.
    assert drift < 3e-4
    assert np.all(r["U_strain"] == 0.0)
    assert np.allclose(r["E_total"], r["T_kinetic"] + r["V_gravity"] + r["U_strain"], rtol=0, atol=1e-9)


def test_call_sequence_and_percent_in_log_messages(fmu_path, tmp_path):
    scene = tmp_path / "100%.json"
    scene.write_text('{"analysis": "dynamic", "plumbing": "rigid-double-pendulum"}')
    calls, messages = [], []
    r = simulate_fmu(fmu_path, stop_time=0.2, output_interval=0.1, debug_logging=True,
                     start_values={"scene": str(scene)},
                     fmi_call_logger=lambda s: calls.append(s),
                     logger=lambda *a: messages.append(a[-1].decode() if isinstance(a[-1], bytes) else str(a[-1])))
    assert r["time"][-1] == pytest.approx(0.2)
    names = [c.split("(")[0] for c in calls]
    for f in ["fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
              "fmi2ExitInitializationMode", "fmi2DoStep", "fmi2Terminate", "fmi2FreeInstance"]:
        assert f in names, f
    assert not [c for c in calls if "-> fmi2Error" in c or "-> fmi2Fatal" in c], calls
    assert any("100%.json" in m for m in messages), messages


# ------------------------------------------------------------------ FMU state

def test_state_save_restore_serialize_resume(md, unzipped, fmu_path):
    s = slave(md, unzipped)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    vr = [v.valueReference for v in md.modelVariables if v.name in OUTS]
    for i in range(3):
        s.doStep(i * 0.1, 0.1)
    st = s.getFMUstate()
    blob = s.serializeFMUstate(st)
    for i in range(3, 6):
        s.doStep(i * 0.1, 0.1)
    a = s.getReal(vr)
    s.setFMUstate(st)
    for i in range(3, 6):
        s.doStep(i * 0.1, 0.1)
    assert s.getReal(vr) == a
    st2 = s.deSerializeFMUstate(blob)
    s.setFMUstate(st2)
    for i in range(3, 6):
        s.doStep(i * 0.1, 0.1)
    assert s.getReal(vr) == a
    s.freeFMUstate(st)
    s.freeFMUstate(st2)
    s.terminate()
    s.freeInstance()
    # Resume a run from the blob in simulate_fmu.
    t = slave(md, unzipped, "resume")
    r = simulate_fmu(fmu_path, start_time=0.3, stop_time=0.6, output_interval=0.1, fmu_state=blob,
                     initialize=False, fmu_instance=t, terminate=False, output=OUTS)
    order = [v.name for v in md.modelVariables if v.name in OUTS]  # the order of vr
    got = np.array([r[n][-1] for n in order])
    assert r["time"][-1] == pytest.approx(0.6)
    # fmpy's points 0.3 + n·0.1 differ in the last bits from the loop's i·0.1, hence not bitwise
    assert np.max(np.abs(got - np.array(a)) / np.maximum(1.0, np.abs(got))) < 1e-9, (got, a)
    t.terminate()
    t.freeInstance()


# ------------------------------------------------------------------ misuse

def raw(s, name):
    return getattr(s.dll, name)


def test_wrong_guid_is_refused(md, unzipped, capfd):
    # fmpy raises when fmi2Instantiate returns NULL; the FMU's log names both GUIDs.
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave(md, unzipped, guid="{00000000-0000-0000-0000-000000000000}")
    log = capfd.readouterr().out
    assert "Wrong GUID {00000000-0000-0000-0000-000000000000}" in log and md.guid in log, log


def test_misuse_returns_errors_and_the_host_survives(md, unzipped, vrs):
    s = slave(md, unzipped)
    c = s.component
    do = raw(s, "fmi2DoStep")
    assert do(c, 0.0, 0.1, fmi2True) == 3, "DoStep before initialization"
    for name, v in [("young", -1.0), ("poisson", 0.5), ("thickness", float("nan")), ("pivot.x", float("inf"))]:
        with pytest.raises(FMICallException):
            s.setReal([vrs[name]], [v])
    with pytest.raises(FMICallException):
        s.setInteger([vrs["mesh_level"]], [0])
    with pytest.raises(FMICallException):
        s.setInteger([vrs["mesh_level"]], [10**6])
    with pytest.raises(FMICallException):
        s.getReal([99999])
    get_real = raw(s, "fmi2GetReal")
    assert get_real(c, None, 1, None) == 3, "NULL arrays"
    assert get_real(None, None, 0, None) == 3, "NULL component"
    s.setupExperiment(startTime=0.0, stopTime=0.5)
    s.enterInitializationMode()
    s.exitInitializationMode()
    assert do(c, 0.0, 0.0, fmi2True) == 3, "h = 0"
    assert do(c, 0.0, -0.1, fmi2True) == 3, "h < 0"
    assert do(c, 0.2, 0.1, fmi2True) == 3, "wrong communication point"
    assert do(c, 0.0, 0.6, fmi2True) == 3, "past stop time"
    assert do(c, 0.0, 0.5, fmi2True) == 0
    with pytest.raises(FMICallException):
        s.setReal([vrs["young"]], [1e9])  # fixed parameter after initialization
    s.terminate()
    assert do(c, 0.5, 0.1, fmi2True) == 3, "DoStep after Terminate"
    s.freeInstance()


def test_bad_scene_and_uri_name_the_file(fmu_path, tmp_path):
    bad = tmp_path / "broken.json"
    bad.write_text('{"analysis": "dynamic",\n x}')
    cases = [(str(tmp_path / "missing.json"), "missing.json"), (str(bad), "broken.json:2:"),
             ("file://otherhost/x.json", "otherhost")]
    for scene, expect in cases:
        msgs = []
        with pytest.raises(Exception):
            simulate_fmu(fmu_path, stop_time=0.1, output_interval=0.1, start_values={"scene": scene},
                         logger=lambda *a: msgs.append(a[-1].decode() if isinstance(a[-1], bytes) else str(a[-1])))
        assert any(expect in m for m in msgs), (expect, msgs)


def test_forced_panic_returns_error_and_host_survives(md, unzipped):
    code = textwrap.dedent(f"""
        from fmpy.fmi2 import FMU2Slave, fmi2True
        import ctypes
        s = FMU2Slave(guid={md.guid!r}, unzipDirectory={str(unzipped)!r}, modelIdentifier="rkdms", instanceName="panic")
        s.instantiate()
        s.setString([{[v.valueReference for v in md.modelVariables if v.name == "scene"][0]}], ["plumbing_pendulum.json"])
        s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
        vr = (ctypes.c_uint * 1)(1000000); val = (ctypes.c_int * 1)(1)
        assert s.dll.fmi2SetInteger(s.component, vr, 1, val) == 0
        assert s.dll.fmi2DoStep(s.component, 0.0, 0.1, fmi2True) == 3
        assert s.dll.fmi2DoStep(s.component, 0.0, 0.1, fmi2True) == 3  # error state
        assert s.dll.fmi2Reset(s.component) == 0
        print("SURVIVED")
    """)
    env = dict(os.environ, RKDMS_FMU_TEST_PANIC="1")
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "SURVIVED" in p.stdout, p.stdout + p.stderr
    assert "forced panic" in p.stdout + p.stderr


@pytest.mark.filterwarnings("ignore:overflow encountered")
def test_solver_failure_discards_and_fmpy_stops(fmu_path):
    sig = np.array([(0.0, 0.0), (0.15, 0.0), (0.2, 1e308), (1.0, 1e308)],
                   dtype=[("time", np.float64), ("force_D.x", np.float64)])
    msgs = []
    r = simulate_fmu(fmu_path, stop_time=1.0, output_interval=0.1, input=sig, start_values=P, timeout=20,
                     output=["D.z"], logger=lambda *a: msgs.append(a[-1].decode() if isinstance(a[-1], bytes) else str(a[-1])))
    # The step from 0.2 s (force 1e308 from there on) is discarded; fmpy stops at the last
    # successful time with the state kept there.
    assert r["time"][-1] == pytest.approx(0.2, abs=1e-12), r["time"]
    assert np.all(np.isfinite(r["D.z"]))
    assert any("fmi2DoStep from t = 0.2" in m and "state kept at t = 0.2" in m for m in msgs), msgs


# ------------------------------------------------------------------ threads and other masters

def run_instance(md, unzipped, name, force, out):
    s = slave(md, unzipped, name)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([md.modelVariables[[v.name for v in md.modelVariables].index("force_D.y")].valueReference], [force])
    s.exitInitializationMode()
    for i in range(10):
        s.doStep(i * 0.05, 0.05)
    vr = [v.valueReference for v in md.modelVariables if v.name in OUTS]
    out[name] = s.getReal(vr)
    s.terminate()
    s.freeInstance()


def test_parallel_threads_equal_sequential(md, unzipped):
    seq, par = {}, {}
    run_instance(md, unzipped, "a", 10.0, seq)
    run_instance(md, unzipped, "b", -40.0, seq)
    ts = [threading.Thread(target=run_instance, args=(md, unzipped, n, f, par)) for n, f in (("a", 10.0), ("b", -40.0))]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert seq == par
    assert seq["a"] != seq["b"]


# ------------------------------------------------------------------ the shell double pendulum
# The packaged scene (n = 4 mesh, 1 ms internal steps), short end times; more master-driven
# tests of the shell model are in test_fmu_master.py.

T_END = 0.04


@pytest.fixture(scope="session")
def shell_fmpy(fmu_path):
    import time
    t0 = time.perf_counter()
    r = simulate_fmu(fmu_path, stop_time=T_END, output_interval=0.01, output=OUTS + ["U_strain", "constraint_violation", "C.x", "C.y", "C.z"], timeout=120)
    print(f"\nshell pendulum through fmpy: {T_END} s simulated in {time.perf_counter() - t0:.2f} s wall")
    return r


def test_shell_pendulum_matches_rkdms_run(shell_fmpy, tmp_path):
    import json
    scene = json.load(open(os.path.join(ROOT, "scenes", "double_pendulum.json")))
    scene["integrator"]["t_end"] = T_END
    scene["output"] = {"csv": True, "vtk_every": 1000, "plots": False}
    path = tmp_path / "double_pendulum.json"
    path.write_text(json.dumps(scene))
    exe = os.path.join(ROOT, "target", "release", "rkdms")
    subprocess.run([exe, "run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--json"],
                   check=True, capture_output=True, timeout=300)
    rows = np.genfromtxt(tmp_path / "out" / "series.csv", delimiter=",", names=True)
    last = rows[-1]
    assert last["t"] == pytest.approx(T_END, abs=1e-12)
    r = shell_fmpy
    pairs = [("D.x", "dx"), ("D.y", "dy"), ("D.z", "dz"), ("B.x", "bx"), ("B.z", "bz"), ("C.y", "cy"),
             ("v_D.z", "vdz"), ("reaction_A.z", "raz"), ("T_kinetic", "T_kinetic"), ("E_total", "E_total")]
    for fmu_name, csv_name in pairs:
        a, b = r[fmu_name][-1], last[csv_name]
        assert abs(a - b) <= 1e-9 * max(1.0, abs(b)), (fmu_name, a, b)


def test_shell_pendulum_energy_and_joints(shell_fmpy):
    r = shell_fmpy
    m = 2 * 7810 * 0.01 * math.pi * 0.25 / 2   # two octants, ρ h π R²/2 each
    scale = m * 9.81 * 0.5
    drift = np.max(np.abs(r["E_total"] - r["E_total"][0])) / scale
    print(f"shell pendulum: max |E - E0| / (m g R) over {T_END} s = {drift:.3g}, "
          f"max violation {np.max(r['constraint_violation']):.3g} m")
    # Measured 2.2e-8 over 0.04 s (n = 4, 1 ms): bound with a 5x margin.
    assert drift < 1e-7
    assert np.max(r["constraint_violation"]) < 1e-9
    assert np.allclose(r["E_total"], r["T_kinetic"] + r["V_gravity"] + r["U_strain"], rtol=1e-12, atol=1e-9)
    assert r["D.z"][-1] < r["D.z"][0], "D falls"


def test_libcosimpy_agrees_with_fmpy(fmu_path, vrs, shell_fmpy):
    libcosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    ex = libcosim.CosimExecution.from_step_size(step_size=int(0.01e9))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=fmu_path, instance_name="p"))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.simulate_until(target_time=int(T_END * 1e9))
    got = np.array(obs.last_real_values(idx, [vrs[n] for n in OUTS]))
    ref = final(shell_fmpy)
    err = np.max(np.abs(got - ref) / np.maximum(1.0, np.abs(ref)))
    print("libcosim - fmpy, max relative difference:", err)
    # Positions agree to round-off; the reaction (from λ) is the most sensitive output.
    assert err < 1e-11


def test_ecos_agrees_with_fmpy(fmu_path, shell_fmpy):
    ecospy = pytest.importorskip("ecospy")
    from ecospy.EcosSimulation import EcosSimulation
    from ecospy.EcosSimulationStructure import EcosSimulationStructure
    ss = EcosSimulationStructure()
    ss.add_model("p", fmu_path)
    with EcosSimulation(structure=ss, step_size=0.01) as sim:
        sim.init()
        sim.step_until(T_END)
        got = np.array([sim.get_real(f"p::{n}") for n in OUTS])
        sim.terminate()
    ref = final(shell_fmpy)
    err = np.max(np.abs(got - ref) / np.maximum(1.0, np.abs(ref)))
    print("ecos - fmpy, max relative difference:", err)
    # Positions agree to round-off; the reaction (from λ) is the most sensitive output.
    assert err < 1e-11


def test_shell_pendulum_state_replays_bit_for_bit(md, unzipped):
    # With Jacobian reuse the state carries the iteration-matrix record (dynamics.md §8).
    s = slave(md, unzipped, "shell-state", plumbing=False)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    vr = [v.valueReference for v in md.modelVariables if v.name in OUTS]
    for i in range(2):
        s.doStep(i * 0.01, 0.01)
    st = s.getFMUstate()
    blob = s.serializeFMUstate(st)
    for i in range(2, 4):
        s.doStep(i * 0.01, 0.01)
    a = s.getReal(vr)
    s.setFMUstate(st)
    for i in range(2, 4):
        s.doStep(i * 0.01, 0.01)
    assert s.getReal(vr) == a
    st2 = s.deSerializeFMUstate(blob)
    s.setFMUstate(st2)
    for i in range(2, 4):
        s.doStep(i * 0.01, 0.01)
    assert s.getReal(vr) == a
    s.freeFMUstate(st)
    s.freeFMUstate(st2)
    s.terminate()
    s.freeInstance()
