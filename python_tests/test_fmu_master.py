"""The FMU as a master drives it (fmpy's low-level FMU2Slave), on the shell double pendulum:
start values that are the model, inputs that move over the step, tiny internal steps, a lean
binary, bitwise reproducible outputs, and state/misuse on the shell model. Each test below
failed on the FMU before these were fixed (issue 11); every tolerance is stated where used."""
import json
import math
import os
import subprocess
import zipfile

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

REAL_OUTS = ["A.x", "A.y", "A.z", "B.x", "B.y", "B.z", "C.x", "C.y", "C.z", "D.x", "D.y", "D.z",
             "v_D.x", "v_D.y", "v_D.z", "reaction_A.x", "reaction_A.y", "reaction_A.z",
             "T_kinetic", "V_gravity", "U_strain", "E_total", "constraint_violation"]
INT_OUTS = ["newton_iterations", "steps"]


def new(md, unzipped, name="m"):
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate()
    return s


def start(s, stop=None):
    s.setupExperiment(startTime=0.0, stopTime=stop)
    s.enterInitializationMode()
    s.exitInitializationMode()


def outputs(s, vrs):
    return s.getReal([vrs[n] for n in REAL_OUTS]) + s.getInteger([vrs[n] for n in INT_OUTS])


def bits(xs):
    return [float(x).hex() for x in xs]


def run_out(s, vrs, steps=5, h=0.01):
    """Steps from t = 0, returns every output as exact bits, frees the instance."""
    for i in range(steps):
        s.doStep(i * h, h)
    out = bits(outputs(s, vrs))
    s.terminate()
    s.freeInstance()
    return out


# ------------------------------------------------------------------ 1. start values are the model

def test_declared_start_values_are_the_packaged_scene(fmu_path, md):
    scene = json.loads(zipfile.ZipFile(fmu_path).read("resources/double_pendulum.json"))
    start_of = {v.name: v.start for v in md.modelVariables}
    body = scene["bodies"][0]
    expect = {
        "young": body["material"]["young"], "poisson": body["material"]["poisson"],
        "density": body["material"]["density"], "thickness": body["material"]["thickness"],
        "radius": body["map"]["octant"]["radius"], "gravity": scene["gravity"],
        "rho_inf": scene["integrator"]["rho_inf"], "max_step": scene["integrator"]["step"],
        "mesh_level": body["mesh"]["triangle"]["n"],
    }
    pivot = scene["joints"][0]["ground"]["position"]
    expect.update({"pivot.x": pivot[0], "pivot.y": pivot[1], "pivot.z": pivot[2]})
    for name, value in expect.items():
        assert float(start_of[name]) == value, (name, start_of[name], value)
    assert int(start_of["mesh_level"]) == 4, "the shipped scene is the n = 4 mesh"


def test_getters_return_the_start_values_in_and_after_initialization(md, unzipped, vrs):
    # FMI 2.0 allows getters from initialization mode on (not in the instantiated state).
    s = new(md, unzipped)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    params = [v for v in md.modelVariables if v.causality in ("parameter", "input") and v.type == "Real"]
    during = s.getReal([v.valueReference for v in params])
    assert during == [float(v.start) for v in params]
    assert s.getInteger([vrs["mesh_level"]]) == [4], "was 2 while n = 4 ran"
    s.exitInitializationMode()
    assert s.getReal([v.valueReference for v in params]) == during
    assert s.getInteger([vrs["mesh_level"]]) == [4]
    s.terminate()
    s.freeInstance()


def test_writing_every_start_value_runs_the_same_model_bitwise(md, unzipped, vrs):
    """Many masters write every start value; that must not select another model."""
    runs = []
    for write_all in (False, True):
        s = new(md, unzipped, f"all={write_all}")
        if write_all:
            for v in md.modelVariables:
                if v.causality not in ("parameter", "input"):
                    continue
                if v.type == "Real":
                    s.setReal([v.valueReference], [float(v.start)])
                elif v.type == "Integer":
                    s.setInteger([v.valueReference], [int(v.start)])
                else:
                    s.setString([v.valueReference], [v.start])
        start(s)
        runs.append(run_out(s, vrs))
    assert runs[0] == runs[1]


# ------------------------------------------------------------------ 2. inputs that move

def pivot_motion(kind, t):
    """Position and velocity of the pivot a master sends (m, m/s)."""
    if kind == "ramp":      # 0.1 m/s along x
        return np.array([0.1 * t, 0.0, 0.0]), np.array([0.1, 0.0, 0.0])
    w, a = 2 * math.pi * 2.0, 5e-3   # 2 Hz, 5 mm along y: peak speed 0.063 m/s
    return np.array([0.0, a * math.sin(w * t), 0.0]), np.array([0.0, a * w * math.cos(w * t), 0.0])


T_MOVE = 0.3   # the old FMU discarded at t = 0.12-0.2 s under such motions


def drive(md, unzipped, vrs, kind, h, derivatives):
    s = new(md, unzipped, f"{kind}-{h}-{derivatives}")
    s.setInteger([vrs["mesh_level"]], [2])   # 2x2x6 per shell: a fast model for the sweep
    start(s)
    piv = [vrs["pivot.x"], vrs["pivot.y"], vrs["pivot.z"]]
    n = round(T_MOVE / h)
    a_out, expected, reactions = [], [], []
    for k in range(n):
        t = k * h
        p, v = pivot_motion(kind, t)
        s.setReal(piv, list(p))
        if derivatives:
            s.setRealInputDerivatives(piv, [1, 1, 1], list(v))
        s.doStep(t, h)   # raises on fmi2Discard
        a_out.append(s.getReal([vrs["A.x"], vrs["A.y"], vrs["A.z"]]))
        expected.append(p + v * h if derivatives else p)
        reactions.append(s.getReal([vrs["reaction_A.x"], vrs["reaction_A.y"], vrs["reaction_A.z"]]))
    d = np.array(s.getReal([vrs["D.x"], vrs["D.y"], vrs["D.z"]]))
    viol = s.getReal([vrs["constraint_violation"]])[0]
    s.terminate()
    s.freeInstance()
    return d, np.array(a_out), np.array(expected), np.array(reactions), viol


@pytest.mark.parametrize("kind", ["ramp", "sine"])
def test_moving_pivot_at_master_step_sizes_with_and_without_derivatives(md, unzipped, vrs, kind):
    runs = {(h, dv): drive(md, unzipped, vrs, kind, h, dv)
            for h in (0.001, 0.01, 0.05) for dv in (False, True)}
    ref = runs[(0.001, True)][0]
    for (h, dv), (d, a_out, expected, reactions, viol) in runs.items():
        # A is where the pivot trajectory ends: the value set (ramp over the step) or its
        # first-order extrapolation; exact up to the round-off of the ramp (|A| < 0.1 m).
        assert np.max(np.abs(a_out - expected)) < 1e-15, (h, dv)
        assert viol < 1e-9, (h, dv, viol)
        err = np.linalg.norm(d - ref)
        print(f"{kind}: h = {h * 1e3:g} ms, derivatives {dv}: |D - D_ref| = {err:.3e} m, "
              f"max |reaction_A| = {np.max(np.linalg.norm(reactions, axis=1)):.1f} N")
        if dv and kind == "ramp":
            # With the exact velocity every step size prescribes the same linear motion on the
            # same 1 ms internal grid: round-off only.
            assert err < 1e-10, (h, err)
    # Without derivatives the pivot lags one communication step: an O(h) error while h is
    # short against the shells' response (1 -> 10 ms: 3.4e-5 -> 7.6e-4 m for the ramp with the
    # projected curvature). At 50 ms the delay reaches that response and the lag need not grow
    # further (ramp: 5.4e-4 m; the bound below still holds).
    lag = {h: np.linalg.norm(runs[(h, False)][0] - ref) for h in (0.001, 0.01, 0.05)}
    assert lag[0.001] < min(lag[0.01], lag[0.05]), lag
    assert lag[0.01] > 5.0 * lag[0.001], lag
    if kind == "sine":
        # First-order extrapolation beats the ramp where h ω is small (10 ms: h ω = 0.13;
        # measured 3.0e-5 against 1.2e-4 m); at 50 ms (h ω = 0.63) both are O(h) and alike.
        with_d = np.linalg.norm(runs[(0.01, True)][0] - ref)
        assert with_d < 0.5 * lag[0.01], (with_d, lag[0.01])
    # Bound: the lag v_max·h of the pivot moves D by a few times that offset (measured at
    # 50 ms: 2.4 v_max h for the ramp, 0.14 v_max h for the sine).
    vmax = 0.1 if kind == "ramp" else 5e-3 * 2 * math.pi * 2.0
    assert lag[0.05] < 4.0 * vmax * 0.05, lag


def test_a_step_change_of_the_pivot_is_reached_by_a_ramp(md, unzipped, vrs):
    """A master that jumps the pivot by 5 mm: the FMU moves it there over the next step."""
    s = new(md, unzipped)
    s.setInteger([vrs["mesh_level"]], [2])
    start(s)
    s.doStep(0.0, 0.01)
    s.setReal([vrs["pivot.x"]], [5e-3])
    s.doStep(0.01, 0.01)
    # A is the shell point on the pivot: it meets the joint to the round-off of |x| ~ 5 mm.
    assert s.getReal([vrs["A.x"]])[0] == pytest.approx(5e-3, abs=1e-17)
    for k in range(2, 10):
        s.doStep(k * 0.01, 0.01)
    assert s.getReal([vrs["A.x"]])[0] == pytest.approx(5e-3, abs=1e-17)
    assert s.getReal([vrs["constraint_violation"]])[0] < 1e-9
    s.terminate()
    s.freeInstance()


def test_a_force_step_is_held_and_derivatives_last_one_step(md, unzipped, vrs):
    base = []
    for mode in ("held", "derivative"):
        s = new(md, unzipped, mode)
        s.setInteger([vrs["mesh_level"]], [2])
        start(s)
        s.setReal([vrs["force_D.z"]], [-200.0])
        if mode == "derivative":
            s.setRealInputDerivatives([vrs["force_D.z"]], [1], [0.0])  # a zero derivative changes nothing
        base.append(run_out(s, vrs))
    assert base[0] == base[1]


# ------------------------------------------------------------------ 3. a lean binary

def test_the_shipped_library_is_stripped(unzipped, md):
    so = os.path.join(unzipped, "binaries", "linux64", md.coSimulation.modelIdentifier + ".so")
    size = os.path.getsize(so)
    print(f"shipped library: {size / 1e6:.1f} MB")
    assert size < 10e6, "the unstripped release library is about 47 MB"
    sections = subprocess.run(["readelf", "-S", "-W", so], capture_output=True, text=True, check=True).stdout
    assert ".debug_" not in sections


# ------------------------------------------------------------------ 4. tiny internal steps

def test_tiny_internal_steps_converge(md, unzipped, vrs):
    res = {}
    for max_step, span in ((1e-3, 1e-5), (1e-6, 1e-5), (1e-7, 1e-5)):
        s = new(md, unzipped, f"h={max_step}")
        s.setReal([vrs["max_step"]], [max_step])
        start(s)
        s.doStep(0.0, span)   # raised fmi2Discard at t = 0 for 1e-7 before
        res[max_step] = (np.array(s.getReal([vrs["D.x"], vrs["D.z"], vrs["reaction_A.z"]])),
                         s.getInteger([vrs["steps"], vrs["newton_iterations"]]))
        s.terminate()
        s.freeInstance()
    for h in (1e-6, 1e-7):
        (d, (steps, its)), (d0, _) = res[h], res[1e-3]
        assert steps == round(1e-5 / h)
        assert its <= 2 * steps, "one or two Newton iterations per tiny step"
        # Positions move ~1e-10 m in 10 µs: the step sizes agree to round-off.
        assert np.max(np.abs(d[:2] - d0[:2])) < 1e-13, (h, d, d0)
        # The reaction comes from λ, resolved to ~ε|q|m/(βh²) (about 0.01 N at 1e-7 s).
        assert abs(d[2] - d0[2]) < 0.05, (h, d[2], d0[2])


# ------------------------------------------------------------------ 5. bitwise outputs

def test_outputs_are_bitwise_reproducible_across_instances(md, unzipped, vrs):
    # The old parallel sum differed in 1 of 3 runs of this length (it depends on how the
    # threads split the work, so six runs make a miss unlikely, not impossible).
    runs = set()
    for k in range(6):
        s = new(md, unzipped, f"rep{k}")
        start(s)
        runs.add(tuple(run_out(s, vrs)))
    assert len(runs) == 1, "U_strain was a parallel sum and varied in its last bit"


# ------------------------------------------------------------------ state and misuse on the shell model

def test_shell_state_with_pending_input_derivatives_replays_in_a_new_instance(md, unzipped, vrs):
    s = new(md, unzipped, "src")
    s.setInteger([vrs["mesh_level"]], [2])
    start(s)
    s.doStep(0.0, 0.01)
    s.setReal([vrs["pivot.x"]], [1e-3])
    s.setRealInputDerivatives([vrs["pivot.x"]], [1], [0.1])
    blob = s.serializeFMUstate(s.getFMUstate())   # taken between the input and its step
    for i in range(1, 4):
        s.doStep(i * 0.01, 0.01)
    a = bits(outputs(s, vrs))
    s.terminate()
    s.freeInstance()
    t = new(md, unzipped, "dst")
    t.setInteger([vrs["mesh_level"]], [2])
    start(t)
    t.setFMUstate(t.deSerializeFMUstate(blob))
    for i in range(1, 4):
        t.doStep(i * 0.01, 0.01)
    assert bits(outputs(t, vrs)) == a
    t.terminate()
    t.freeInstance()


def test_shell_misuse_returns_errors_with_messages(md, unzipped, vrs):
    s = new(md, unzipped)
    s.setInteger([vrs["mesh_level"]], [1])
    start(s, stop=0.05)
    do = s.dll.fmi2DoStep
    bad = [
        (lambda: s.setRealInputDerivatives([vrs["pivot.x"]], [0], [1.0]), "order 0"),
        (lambda: s.setRealInputDerivatives([vrs["pivot.x"]], [3], [1.0]), "order 3"),
        (lambda: s.setRealInputDerivatives([vrs["D.x"]], [1], [1.0]), "an output"),
        (lambda: s.setRealInputDerivatives([vrs["pivot.x"]], [1], [float("nan")]), "NaN"),
        (lambda: s.setReal([vrs["pivot.y"]], [float("nan")]), "NaN input"),
        (lambda: s.setReal([vrs["thickness"]], [0.02]), "fixed parameter after initialization"),
        (lambda: s.setInteger([vrs["mesh_level"]], [3]), "fixed parameter after initialization"),
    ]
    for call, why in bad:
        with pytest.raises(FMICallException) as e:
            call()
        assert e.value.status == 3, why
    assert do(s.component, 0.0, 0.06, 1) == 3, "past the stop time"
    assert do(s.component, 0.01, 0.01, 1) == 3, "wrong communication point"
    assert do(s.component, 0.0, float("nan"), 1) == 3, "NaN step"
    s.doStep(0.0, 0.05)   # still usable after the refused calls
    assert s.getReal([vrs["constraint_violation"]])[0] < 1e-9
    s.terminate()
    s.freeInstance()
