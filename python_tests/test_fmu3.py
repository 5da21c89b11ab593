"""The FMI 3.0 FMU (RKDMS_FMU3 or target/fmu/rkdms_fmi3.fmu, built by `rkdms fmu --fmi 3`)
through fmpy: validation, layout, simulation, bitwise agreement with the FMI 2.0 FMU for the
same steps and inputs (scalars under the same names, arrays beside them), FMU state and misuse."""
import os
import pathlib
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

ROOT = pathlib.Path(__file__).resolve().parent.parent
P = {"scene": "plumbing_pendulum.json"}
ARRAYS = {"pos_A": "A", "pos_B": "B", "pos_C": "C", "pos_D": "D"}


@pytest.fixture(scope="session")
def fmu3_path():
    p = pathlib.Path(os.environ.get("RKDMS_FMU3", ROOT / "target" / "fmu" / "rkdms_fmi3.fmu")).resolve()
    assert p.exists(), f"{p} missing: build it with `cargo build --release && target/release/rkdms fmu --fmi 3`"
    return str(p)


@pytest.fixture(scope="session")
def md3(fmu3_path):
    return read_model_description(fmu3_path)


def same_bits(a, b):
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_validate_fmu_reports_no_problems(fmu3_path):
    assert validate_fmu(fmu3_path) == []


def test_layout_and_description(fmu3_path, md3, md):
    with zipfile.ZipFile(fmu3_path) as z:
        names = z.namelist()
    assert "binaries/x86_64-linux/rkdms.so" in names
    assert "resources/double_pendulum.json" in names
    assert md3.fmiVersion == "3.0"
    assert md3.coSimulation is not None and md3.modelExchange is None
    assert md3.coSimulation.canGetAndSetFMUstate and md3.coSimulation.canSerializeFMUstate
    # Every 2.0 variable is there under the same name, value reference and unit.
    v3 = {v.name: v for v in md3.modelVariables}
    for v in md.modelVariables:
        assert v.name in v3, v.name
        assert v3[v.name].valueReference == v.valueReference, v.name
        assert v3[v.name].unit == v.unit, v.name
        assert v3[v.name].description == v.description, v.name
    for a in ARRAYS:
        assert v3[a].shape == (3,), a
        assert v3[a].unit == "m"
    assert {u.name for u in md3.unitDefinitions} >= {"m", "N", "J", "Pa", "s"}


def both(fmu_path, fmu3_path, md, **kw):
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    r2 = simulate_fmu(fmu_path, output=outs, **kw)
    r3 = simulate_fmu(fmu3_path, output=outs + list(ARRAYS), **kw)
    return outs, r2, r3


def check_bitwise(outs, r2, r3):
    assert same_bits(r2["time"], r3["time"])
    for n in outs:
        assert same_bits(r2[n], r3[n]), n
    for a, p in ARRAYS.items():
        stacked = np.stack([r2[f"{p}.{c}"] for c in "xyz"], axis=1)
        assert same_bits(r3[a], stacked), a


def test_simulate_equals_fmi2_bitwise_with_inputs(fmu_path, fmu3_path, md):
    # The same start values and the same input signal (force at D ramping in x; fmpy sets it at
    # every communication point for both): every output equal to the last bit.
    sig = np.array([(0.0, 0.0, 0.0), (0.3, 20.0, -5.0)],
                   dtype=[("time", np.float64), ("force_D.x", np.float64), ("force_D.z", np.float64)])
    outs, r2, r3 = both(fmu_path, fmu3_path, md, stop_time=0.3, output_interval=0.02, input=sig,
                        start_values={**P, "max_step": 2e-3, "rho_inf": 0.8, "pivot.y": 0.01})
    assert len(r3) == 16
    assert r3["D.x"][-1] != r3["D.x"][0]
    check_bitwise(outs, r2, r3)


def test_shell_pendulum_equals_fmi2_bitwise(fmu_path, fmu3_path, md):
    # The packaged shell scene on the coarsest mesh, two communication steps.
    outs, r2, r3 = both(fmu_path, fmu3_path, md, stop_time=0.008, output_interval=0.004,
                        start_values={"mesh_level": 1, "max_step": 2e-3})
    assert r3["steps"][-1] == 2
    check_bitwise(outs, r2, r3)


def slave3(md3, unzipped3, name="p3"):
    s = FMU3Slave(guid=md3.guid, unzipDirectory=unzipped3,
                  modelIdentifier=md3.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate()
    vr = [v.valueReference for v in md3.modelVariables if v.name == "scene"]
    s.setString(vr, [P["scene"]])
    return s


@pytest.fixture(scope="session")
def unzipped3(fmu3_path, tmp_path_factory):
    return extract(fmu3_path, unzipdir=str(tmp_path_factory.mktemp("fmu3")))


def test_state_serialization_replays_bitwise_and_misuse_raises(md3, unzipped3):
    vr = {v.name: v.valueReference for v in md3.modelVariables}
    s = slave3(md3, unzipped3)
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    t = 0.0
    for _ in range(3):
        s.doStep(t, 0.05)
        t += 0.05
    blob = s.serializeFMUState(s.getFMUState())
    def run(x):
        tt = t
        for _ in range(3):
            x.doStep(tt, 0.05)
            tt += 0.05
        return np.array(x.getFloat64([vr["pos_D"], vr["E_total"]], 4))
    first = run(s)
    other = slave3(md3, unzipped3, "q3")
    other.setFMUState(other.deserializeFMUState(blob))
    assert same_bits(run(other), first)
    # Misuse: array size, wrong type, h <= 0, NaN input.
    with pytest.raises(FMICallException):
        s.getFloat64([vr["pos_D"]], 1)
    with pytest.raises(FMICallException):
        s.getFloat64([vr["mesh_level"]])
    with pytest.raises(FMICallException):
        s.doStep(t + 0.15, 0.0)
    with pytest.raises(FMICallException):
        s.setFloat64([vr["force_D.x"]], [float("nan")])
    for x in (s, other):
        x.terminate()
        x.freeInstance()
