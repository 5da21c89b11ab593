"""The sweep file (JSON, or TOML by the .toml suffix), checked against the FMU's
modelDescription.xml. Every error is a SweepError naming the file, the key and the value."""
import hashlib
import itertools
import json
import math
import os

KEYS = {"fmu", "parameters", "fixed", "outputs", "start_time", "stop_time", "step"}


class SweepError(Exception):
    """A user error: printed without a traceback."""


class Spec:
    """A checked sweep: fmu (absolute path), names (swept parameters, in file order), values
    (list per name), fixed (start values common to every point), outputs, start/stop/step, and
    points: [(id, {name: value})] over the Cartesian product, the last parameter varying fastest."""

    def __init__(self, path, data, fmu, names, values, fixed, outputs, start_time, stop_time, step):
        self.path, self.data, self.fmu = path, data, fmu
        self.names, self.values, self.fixed, self.outputs = names, values, fixed, outputs
        self.start_time, self.stop_time, self.step = start_time, stop_time, step
        self.points = [(i, dict(zip(names, combo)))
                       for i, combo in enumerate(itertools.product(*[values[n] for n in names]))]

    def start_values(self, params):
        sv = dict(self.fixed)
        sv.update(params)
        return sv

    def canonical(self):
        """What defines the results (not where the FMU lies): kept in the output directory so that
        a resumed sweep can tell it is the same sweep."""
        return {"parameters": {n: self.values[n] for n in self.names}, "fixed": self.fixed,
                "outputs": self.outputs, "start_time": self.start_time, "stop_time": self.stop_time,
                "step": self.step}

    def fingerprint(self, fmu_sha256):
        blob = json.dumps({"sweep": self.canonical(), "fmu_sha256": fmu_sha256}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _load(path):
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise SweepError(f"{path}: cannot read the sweep file: {e.strerror}") from None
    if path.endswith(".toml"):
        import tomllib
        try:
            return tomllib.loads(raw.decode())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise SweepError(f"{path}: not valid TOML: {e}") from None
    try:
        return json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        where = f":{e.lineno}:{e.colno}" if hasattr(e, "lineno") else ""
        raise SweepError(f"{path}{where}: not valid JSON: {getattr(e, 'msg', e)}") from None


def _num(path, key, v, integer=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        kind = "an integer" if integer else "a number"
        raise SweepError(f"{path}: {key}: expected {kind}, got {v!r}")
    if isinstance(v, float) and not math.isfinite(v):
        raise SweepError(f"{path}: {key}: expected a finite number, got {v!r}")
    return v


def _range(path, key, r):
    """{"start", "stop", "num"[, "scale": "linear" | "log"]} (both ends included), or
    {"start", "stop", "step"} (integers, stop included)."""
    allowed = {"start", "stop", "num", "scale", "step"}
    for k in r:
        if k not in allowed:
            raise SweepError(f"{path}: {key}.{k}: unknown key (a range has {', '.join(sorted(allowed))})")
    for k in ("start", "stop"):
        if k not in r:
            raise SweepError(f"{path}: {key}: a range needs '{k}'")
    a, b = _num(path, f"{key}.start", r["start"]), _num(path, f"{key}.stop", r["stop"])
    if "step" in r:
        s = _num(path, f"{key}.step", r["step"], integer=True)
        if s <= 0 or not isinstance(a, int) or not isinstance(b, int):
            raise SweepError(f"{path}: {key}.step: an integer range needs integer start/stop and step > 0, got {r!r}")
        return list(range(a, b + 1, s))
    if "num" not in r:
        raise SweepError(f"{path}: {key}: a range needs 'num' (or an integer 'step')")
    n = _num(path, f"{key}.num", r["num"], integer=True)
    if n < 1:
        raise SweepError(f"{path}: {key}.num: expected at least 1, got {n!r}")
    scale = r.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise SweepError(f"{path}: {key}.scale: expected 'linear' or 'log', got {scale!r}")
    if n == 1:
        return [float(a)]
    if scale == "log":
        if a <= 0 or b <= 0:
            raise SweepError(f"{path}: {key}: a log range needs start and stop > 0, got {a!r}, {b!r}")
        la, lb = math.log10(a), math.log10(b)
        vals = [10 ** (la + (lb - la) * i / (n - 1)) for i in range(n)]
    else:
        vals = [a + (b - a) * i / (n - 1) for i in range(n)]
    vals[0], vals[-1] = float(a), float(b)
    return vals


def _typed(path, key, var, v):
    t = var.type
    if t == "Real":
        return float(_num(path, key, v))
    if t in ("Integer", "Enumeration"):
        return int(_num(path, key, v, integer=True))
    if t == "Boolean":
        if not isinstance(v, bool):
            raise SweepError(f"{path}: {key}: expected true or false, got {v!r}")
        return v
    if not isinstance(v, str):
        raise SweepError(f"{path}: {key}: expected a string, got {v!r}")
    return v


def load(path, fmu_override=None):
    """Reads and checks the sweep file; returns a Spec."""
    path = str(path)
    data = _load(path)
    if not isinstance(data, dict):
        raise SweepError(f"{path}: expected an object at the top level, got {type(data).__name__}")
    for k in data:
        if k not in KEYS:
            raise SweepError(f"{path}: {k}: unknown key (allowed: {', '.join(sorted(KEYS))})")

    base = os.path.dirname(os.path.abspath(path))
    fmu = fmu_override or data.get("fmu") or os.environ.get("RKDMS_FMU")
    if not fmu:
        raise SweepError(f"{path}: fmu: no FMU given (set 'fmu' in the file, --fmu, or RKDMS_FMU)")
    if not isinstance(fmu, str):
        raise SweepError(f"{path}: fmu: expected a path, got {fmu!r}")
    if fmu_override is None and data.get("fmu"):
        fmu = os.path.join(base, fmu)
    fmu = os.path.abspath(fmu)
    if not os.path.isfile(fmu):
        raise SweepError(f"{path}: fmu: {fmu} does not exist")
    from fmpy import read_model_description
    try:
        md = read_model_description(fmu)
    except Exception as e:  # noqa: BLE001
        raise SweepError(f"{path}: fmu: {fmu} is not a readable FMU: {e}") from None
    if md.coSimulation is None:
        raise SweepError(f"{path}: fmu: {fmu} has no co-simulation interface")
    variables = {v.name: v for v in md.modelVariables}

    def param(key, name):
        v = variables.get(name)
        if v is None:
            raise SweepError(f"{path}: {key}: the FMU has no variable {name!r}")
        if v.causality not in ("parameter", "input") and v.variability != "tunable":
            raise SweepError(f"{path}: {key}: {name!r} is not a parameter or input (causality {v.causality})")
        return v

    params = data.get("parameters")
    if not isinstance(params, dict) or not params:
        raise SweepError(f"{path}: parameters: expected an object of parameter names and their values, got {params!r}")
    names, values = [], {}
    for name, spec in params.items():
        key = f"parameters.{name}"
        var = param(key, name)
        if isinstance(spec, list):
            if not spec:
                raise SweepError(f"{path}: {key}: empty list of values")
            raw = spec
        elif isinstance(spec, dict):
            raw = _range(path, key, spec)
        else:
            raw = [spec]
        vals = [_typed(path, f"{key}[{i}]", var, x) for i, x in enumerate(raw)]
        if len(set(map(repr, vals))) != len(vals):
            raise SweepError(f"{path}: {key}: repeated values in {vals!r}")
        names.append(name)
        values[name] = vals

    fixed_raw = data.get("fixed", {})
    if not isinstance(fixed_raw, dict):
        raise SweepError(f"{path}: fixed: expected an object of start values, got {fixed_raw!r}")
    fixed = {}
    for name, v in fixed_raw.items():
        if name in values:
            raise SweepError(f"{path}: fixed.{name}: also a swept parameter")
        fixed[name] = _typed(path, f"fixed.{name}", param(f"fixed.{name}", name), v)

    outputs = data.get("outputs")
    if not isinstance(outputs, list) or not outputs or not all(isinstance(o, str) for o in outputs):
        raise SweepError(f"{path}: outputs: expected a list of variable names, got {outputs!r}")
    for i, o in enumerate(outputs):
        if o not in variables:
            raise SweepError(f"{path}: outputs[{i}]: the FMU has no variable {o!r}")
        if variables[o].type not in ("Real", "Integer"):
            raise SweepError(f"{path}: outputs[{i}]: {o!r} is a {variables[o].type}; only Real and Integer outputs are recorded")
    if len(set(outputs)) != len(outputs):
        raise SweepError(f"{path}: outputs: repeated names in {outputs!r}")

    start = float(_num(path, "start_time", data.get("start_time", 0.0)))
    if "stop_time" not in data:
        raise SweepError(f"{path}: stop_time: missing")
    stop = float(_num(path, "stop_time", data["stop_time"]))
    if not stop > start:
        raise SweepError(f"{path}: stop_time: expected a value greater than start_time = {start!r}, got {stop!r}")
    if "step" not in data:
        raise SweepError(f"{path}: step: missing (the communication step, s)")
    step = float(_num(path, "step", data["step"]))
    if not step > 0:
        raise SweepError(f"{path}: step: expected a value > 0, got {step!r}")
    return Spec(path, data, fmu, names, values, fixed, outputs, start, stop, step)
