#!/usr/bin/env python3
"""Error map of the hemisphere with an 18 degree hole (docs/study/hemisphere_error.md).

Each run is `rkdms run` on a copy of scenes/hemisphere_hole.json with a few keys changed
(thickness, load scale, mesh, diagonal, basis options, geometry fit, load spreading); it prints one
JSON line per run. Scenes and outputs go to /tmp/hemi_runs/. One thread (RAYON_NUM_THREADS=1).

    python3 scripts/hemisphere_error.py RUN_JSON ...     # each arg a JSON dict of overrides
    e.g. '{"n":16,"membrane":"regge1","quad":"proj1-deg2"}'

Keys: n, diagonal, t (thickness; the load is scaled by (t/0.04)^3), linear (bool: one step at
load x 1e-6, values scaled back by 1e6),
membrane, quad, offset, stab (membrane_stabilization alpha), cp (l2 | quasi_interpolant), spread (a: each point load becomes a uniform load on a 2a x a patch
 at the equator, parametric = arc length units; 0 = point load), steps (max increment).
"""
import json, math, os, subprocess, sys, time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXE = os.path.join(ROOT, "target", "release", "rkdms")
TMP = "/tmp/hemi_runs"
R, T0 = 10.0, 0.04
Q = math.pi / 2 * R  # parametric position of the equator and of the x = 0 plane


def scene(o):
    s = json.load(open(os.path.join(ROOT, "scenes", "hemisphere_hole.json")))
    n = o.get("n", 16)
    s["mesh"]["rectangle"].update(nx=n, ny=n, diagonal=o.get("diagonal", "slash"))
    t = o.get("t", T0)
    s["material"]["thickness"] = t
    scale = (t / T0) ** 3 * (1e-6 if o.get("linear") else 1.0)
    b = {"membrane_strain": o.get("membrane", "regge1"), "quadrature": o.get("quad", "proj1-deg2")}
    if "offset" in o:
        b["knot_offset"] = o["offset"]
    if "stab" in o:
        b["membrane_stabilization"] = o["stab"]
    s["basis"] = b
    # The paper command fits the hole hemisphere with the quasi-interpolant; scenes default to l2.
    s["control_points"] = o.get("cp", "quasi_interpolant")
    a = o.get("spread", 0.0)
    loads = []
    for l in s["loads"]:
        p, f = l["point"]["point"], [scale * c for c in l["point"]["force"]]
        if a == 0.0:
            loads.append({"point": {"point": p, "force": f}})
            continue
        # A uniform load on the patch [Q - a, Q] x [0, a] (A) or x [Q - a, Q] (B), the quarter's
        # share of a 2a x a patch centred on the load point at the equator, as a (k+1)^2 grid of
        # point forces with trapezoid weights (the total stays f).
        k = 8
        eta = [p[1] + a * j / k for j in range(k + 1)] if p[1] == 0.0 else [p[1] - a * j / k for j in range(k + 1)]
        xi = [p[0] - a * i / k for i in range(k + 1)]
        w = [0.5 if i in (0, k) else 1.0 for i in range(k + 1)]
        sw = sum(w) ** 2
        for wi, x in zip(w, xi):
            for wj, y in zip(w, eta):
                loads.append({"point": {"point": [x, y], "force": [c * wi * wj / sw for c in f]}})
    s["loads"] = loads
    mi = o.get("steps", 0.2)
    s["steps"] = (
        {"load_stepping": {"lambda_end": 1.0, "initial_increment": 1.0, "max_increment": 1.0}}
        if o.get("linear")
        else {"load_stepping": {"lambda_end": 1.0, "initial_increment": min(0.1, mi), "max_increment": mi}}
    )
    d = 1 / math.sqrt(2)
    s["probes"] = [
        {"name": "A", "point": [Q, 0.0], "direction": [1, 0, 0]},
        {"name": "B", "point": [Q, Q], "direction": [0, -1, 0]},
        # away from the loads: hole edge on both planes and the equator between A and B
        {"name": "C", "point": [math.pi, 0.0], "direction": [1, 0, 0]},
        {"name": "D", "point": [math.pi, Q], "direction": [0, -1, 0]},
        {"name": "E", "point": [Q, Q / 2], "direction": [d, d, 0]},
    ]
    s["output"] = {"vtk": False, "csv": False}
    return s, scale


def run(o):
    os.makedirs(TMP, exist_ok=True)
    tag = "_".join(f"{k}{v}" for k, v in sorted(o.items())).replace("/", "")
    s, scale = scene(o)
    path = os.path.join(TMP, tag + ".json")
    json.dump(s, open(path, "w"))
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    t0 = time.time()
    p = subprocess.run([EXE, "run", path, "--json", "--quiet", "--out", path[:-5]],
                       capture_output=True, text=True, env=env)
    wall = time.time() - t0
    out = dict(o, wall=round(wall, 2))
    if p.returncode != 0:
        out["error"] = p.stderr.strip().splitlines()[-1:] if p.stderr else "failed"
        return out
    d = json.loads(p.stdout)
    last = d["levels"][-1]
    out["dofs"] = d["dofs"]
    out["lambda"] = last["lambda"]
    # Nonlinear: the displacements themselves (the load is P = 400 (t/0.04)^3, so the
    # bending-dominated response stays comparable across t). Linear: scaled back by 1e6 only.
    back = 1e-6 if o.get("linear") else 1.0
    for q in last["probes"]:
        out["u" + q["name"]] = q["along"] / back
    out["factorizations"] = sum(l.get("iterations", 0) for l in d["levels"])
    return out


def key(d):
    return (d.get("code", "ours"), d.get("n"), d.get("t", T0), bool(d.get("linear")),
            d.get("membrane", "regge1"), d.get("quad", "proj1-deg2"), d.get("diagonal", "slash"),
            d.get("offset", 0.4), d.get("spread", 0.0), d.get("cp", "quasi_interpolant"))


def table(rows):
    """Markdown tables of the thickness sweep: error of 16x16x2 against the fine mesh at each t."""
    got = {key(d): d for d in rows if "uA" in d}

    def find(code, n, t, lin, m="regge1", q="proj1-deg2"):
        return got.get((code, n, t, lin, m, q, "slash", 0.4, 0.0, "quasi_interpolant"))

    def err(d, r):
        return f"{100 * (d['uA'] / r['uA'] - 1):+.2f} / {100 * (d['uB'] / r['uB'] - 1):+.2f} %" if d and r else "—"

    variants = [("exact", "cells-centroid"), ("l2-p1", "proj1-deg2"), ("regge1", "cells-centroid"),
                ("regge1", "proj1-deg2")]
    # The last variant's column also gives 32x32x2 in brackets.
    for lin, nref in [(True, 64), (False, 48)]:
        print(f"| R/t | t | ours {nref}x{nref}x2 uA / uB | " + " | ".join(f"16x16x2 {m} + {q}" for m, q in variants)
              + " | Kratos Q4 16x16 (vs its 64x64) |" if lin else
              f"| R/t | t | ours {nref}x{nref}x2 uA / uB | " + " | ".join(f"16x16x2 {m} + {q}" for m, q in variants)
              + " | Kratos Q4 16x16 (vs our 48x48x2) |")
        print("|---" * (4 + len(variants)) + "|")
        for t in [0.4, 0.2, 0.1, 0.04, 0.02, 0.01, 0.004]:
            r = find("ours", nref, t, lin)
            if not r:
                continue
            cells = [err(find("ours", 16, t, lin, m, q), r) for m, q in variants]
            c32 = find("ours", 32, t, lin)
            if c32:
                cells[-1] += f" ({err(c32, r)})"
            k16 = find("kratos-q4", 16, t, lin, "regge1", "proj1-deg2")
            kref = find("kratos-q4", 64, t, lin, "regge1", "proj1-deg2") if lin else r
            print(f"| {R / t:.0f} | {t} | {r['uA']:.4f} / {r['uB']:.4f} | " + " | ".join(cells)
                  + f" | {err(k16, kref)} |")
        print()


if __name__ == "__main__":
    if sys.argv[1:2] == ["--table"]:
        # python3 scripts/hemisphere_error.py --table scripts/hemisphere_error_runs.jsonl
        table([json.loads(l) for f in sys.argv[2:] for l in open(f) if l.startswith("{")])
    else:
        for a in sys.argv[1:]:
            print(json.dumps(run(json.loads(a))), flush=True)
