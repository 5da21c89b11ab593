"""The peer race (issue 12, item 4): Kratos' thin corotational quad and triangle against
`rkdms paper CASE` on the same problems, in one run, one thread each.

    python bench/peers/race.py [--quick | --smoke] [--out DIR] [CASE ...]

CASE: hemisphere-hole, clamped-plate, clamped-plate-dead, pull-out-cylinder (default: all). Per case it runs
every Kratos mesh (bench/peers/kratos_shell.py, one process per mesh, OMP_NUM_THREADS=1), then
`target/release/rkdms paper CASE --json ...` (RAYON_NUM_THREADS=1), writes OUT/CASE.json,
OUT/CASE.md and the work-precision chart OUT/CASE-work-precision.{svg,png}, and prints the
time-to-1 % of each code and our ratio to the best peer. Normally run through
scripts/bench_peers.sh, which sets up the venv and builds the binary.
"""

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
BIN = os.path.join(ROOT, "target", "release", "rkdms")
BAND = 0.01

# Reference quantities (ours: src/cases/*.rs; benchmarks.md).
REFERENCES = {
    "hemisphere-hole": {"uA": 4.067, "uB": 8.178},
    "clamped-plate": {"w_over_h": 2.2507},
    "pull-out-cylinder": {"uA": 2.768, "uB": 4.551, "uC": 3.269},
}
# Variants of a case: name -> (our case, extra arguments of kratos_shell.py).
VARIANTS = {"clamped-plate-dead": ("clamped-plate", ["--dead"])}
REFERENCES["clamped-plate-dead"] = REFERENCES["clamped-plate"]
REF_SOURCE = {
    "hemisphere-hole": "Sze, Liu & Lo 2004 (ABAQUS S4R 16x16 quarter): radial uA (pulled, outward) 4.067, uB (pushed, inward) 8.178 at P = 400",
    "clamped-plate": "ABAQUS 1600 S4R (paper Fig. 18): w/h = 2.2507 at the centre, qbar = 375",
    "pull-out-cylinder": "Sze, Liu & Lo 2004 (ABAQUS S4R 24x36 octant): w_A 2.768, -u_B 4.551, -u_C 3.269 at P = 40 000",
}
REF_SOURCE["clamped-plate-dead"] = REF_SOURCE["clamped-plate"] + " (the pressure type of the reference is not stated; this variant uses a dead load)"

# Mesh sequences. Kratos: N of an N x N quad grid (the triangles split each cell in two, our
# "/" diagonal); the cylinder's N is NS (NY = 2N/3). Ours: the --meshes of `rkdms paper`.
# "ours" entries: (label, extra CLI arguments, meshes).
PLANS = {
    "hemisphere-hole": {
        "smoke": {"q4": [4], "t3": [4], "ours": [("dms", ["--quadrature", "cells-deg1", "--step", "50"], ["4"])]},
        "quick": {"q4": [8, 16], "t3": [8, 16, 32],
                  "ours": [("dms", ["--quadrature", "cells-deg1", "--step", "50"], ["8", "16"]),
                           ("dms-regge1-proj1", ["--quadrature", "proj1-deg2", "--step", "50", "--membrane-strain", "regge1"], ["16", "24", "32"]),
                           ("dms-regge1-stab", ["--quadrature", "proj1-deg2", "--step", "50", "--membrane-strain", "regge1-stab"], ["8", "12", "16", "24"])]},
        "full": {"q4": [8, 16, 32], "t3": [8, 16, 32, 64],
                 "ours": [("dms", ["--quadrature", "cells-deg1", "--step", "50"], ["16", "32", "64", "96"]),
                          ("dms-regge1", ["--quadrature", "cells-centroid", "--step", "50", "--membrane-strain", "regge1"], ["16", "32", "48", "64"]),
                          ("dms-regge1-proj1", ["--quadrature", "proj1-deg2", "--step", "50", "--membrane-strain", "regge1"], ["16", "24", "32", "40", "48"]),
                          ("dms-regge1-stab", ["--quadrature", "proj1-deg2", "--step", "50", "--membrane-strain", "regge1-stab"], ["8", "12", "16", "24", "32"])]},
    },
    "clamped-plate": {
        "smoke": {"q4": [4], "t3": [4], "ours": [("dms", ["--follower", "--quadrature", "cells-deg1"], ["I"])]},
        "quick": {"q4": [8, 16], "t3": [8, 16],
                  "ours": [("dms", ["--follower", "--quadrature", "cells-deg1"], ["I", "II"]),
                           ("dms-biot", ["--follower", "--quadrature", "cells-deg1", "--membrane-law", "biot"], ["I", "II"]),
                           ("dms-regge1-stab", ["--follower", "--quadrature", "proj1-deg2", "--membrane-strain", "regge1-stab"], ["I", "II"]),
                           ("dms-biot-regge1-stab", ["--follower", "--quadrature", "proj1-deg2", "--membrane-law", "biot", "--membrane-strain", "regge1-stab"], ["I", "II"])]},
        "full": {"q4": [8, 16, 32], "t3": [8, 16, 32, 64],
                 "ours": [("dms", ["--follower", "--quadrature", "cells-deg1"], ["I", "II", "III", "40"]),
                          ("dms-biot", ["--follower", "--quadrature", "cells-deg1", "--membrane-law", "biot"], ["I", "II", "III"])]},
    },
    "clamped-plate-dead": {
        "smoke": {"q4": [4], "t3": [4], "ours": [("dms", ["--quadrature", "cells-deg1"], ["I"])]},
        "quick": {"q4": [8, 16], "t3": [8, 16],
                  "ours": [("dms", ["--quadrature", "cells-deg1"], ["I", "II"]),
                           ("dms-biot", ["--quadrature", "cells-deg1", "--membrane-law", "biot"], ["I", "II"])]},
        "full": {"q4": [8, 16, 32], "t3": [8, 16, 32, 64],
                 "ours": [("dms", ["--quadrature", "cells-deg1"], ["I", "II", "III", "40"]),
                          ("dms-biot", ["--quadrature", "cells-deg1", "--membrane-law", "biot"], ["I", "II", "III", "40"])]},
    },
    "pull-out-cylinder": {
        "smoke": {"q4": [6], "t3": [6], "ours": [("dms", ["--quadrature", "cells-deg1", "--arc", "0.3"], ["6x4"])]},
        "quick": {"q4": [12, 24], "t3": [12, 24],
                  "ours": [("dms", ["--quadrature", "cells-deg1", "--arc", "0.3"], ["12x8", "24x16"]),
                           ("dms-regge1-stab", ["--quadrature", "proj1-deg2", "--arc", "0.3", "--membrane-strain", "regge1-stab"], ["12x8", "24x16"])]},
        "full": {"q4": [12, 24, 48], "t3": [12, 24, 48],
                 "ours": [("dms", ["--quadrature", "cells-deg1", "--arc", "0.3"], ["12x8", "24x16", "48x32"]),
                          ("dms-regge1-stab", ["--quadrature", "proj1-deg2", "--arc", "0.3", "--membrane-strain", "regge1-stab"], ["12x8", "24x16", "48x32"])]},
    },
}

OURS_ELEMENT = {
    "dms": "rkdms C1 quadratic DMS triangle (rotation-free KL, St. Venant-Kirchhoff membrane)",
    "dms-biot": "rkdms C1 quadratic DMS triangle (rotation-free KL, Biot membrane law)",
    "dms-regge1": "rkdms C1 quadratic DMS triangle with the assumed Regge membrane strain (St. Venant-Kirchhoff), one point per knot cell",
    "dms-regge1-proj1": "rkdms C1 quadratic DMS triangle with the assumed Regge membrane strain and the linear projection of the curvature (St. Venant-Kirchhoff), 3 points per triangle",
    "dms-biot-regge1-stab": "rkdms C1 quadratic DMS triangle with the curvature-stabilized Regge membrane strain and the linear projection of the curvature (Biot membrane law), 3 points per triangle",
    "dms-regge1-stab": "rkdms C1 quadratic DMS triangle with the curvature-stabilized Regge membrane strain and the linear projection of the curvature (St. Venant-Kirchhoff), 3 points per triangle",
}
KRATOS_LABEL = {"q4": "Kratos thin corotational quad (ShellThinElementCorotational3D4N)",
                "t3": "Kratos thin corotational triangle (ShellThinElementCorotational3D3N)"}


def log(msg):
    print(msg, flush=True)


def env1():
    e = dict(os.environ)
    e["OMP_NUM_THREADS"] = "1"
    e["RAYON_NUM_THREADS"] = "1"
    e["OPENBLAS_NUM_THREADS"] = "1"
    e["MKL_NUM_THREADS"] = "1"
    return e


def errors(case, values):
    ref = REFERENCES[case]
    errs = {k: values[k] / v - 1.0 for k, v in ref.items()}
    return errs, max(abs(x) for x in errs.values())


def run_kratos(case, element, n, extra):
    case, more = VARIANTS.get(case, (case, []))
    extra = more + extra
    cmd = [sys.executable, os.path.join(HERE, "kratos_shell.py"), case, element, str(n)] + extra
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env1())
    wall = time.perf_counter() - t0
    lines = [l for l in p.stdout.splitlines() if l.startswith("{")]
    if p.returncode != 0 or not lines:
        return {"code": "kratos", "element": KRATOS_LABEL[element], "mesh": str(n), "failure":
                f"exit {p.returncode}: {p.stderr.strip()[-400:]}", "seconds": wall, "max_error": None}
    row = json.loads(lines[-1])
    row["label"] = f"Kratos {element.upper()}"
    row["command"] = " ".join(["python", "bench/peers/kratos_shell.py", case, element, str(n)] + extra)
    row["loadavg"] = os.getloadavg()[0]
    return row


def run_ours(case, label, args, meshes):
    case = VARIANTS.get(case, (case, []))[0]
    if "--membrane-strain" not in args:
        args = args + ["--membrane-strain", "exact"]  # the "dms" rows are the exact strain
    cmd = [BIN, "paper", case, "--json", "--meshes", ",".join(meshes)] + args
    log("  $ RAYON_NUM_THREADS=1 " + " ".join(["target/release/rkdms"] + cmd[1:]))
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env1(), cwd=ROOT)
    wall = time.perf_counter() - t0
    la = os.getloadavg()[0]
    for l in p.stderr.splitlines():
        log("    " + l)
    out = [l for l in p.stdout.splitlines() if l.startswith("{")]
    if p.returncode != 0 or not out:
        return [{"code": "rkdms", "label": f"ours ({label})", "element": OURS_ELEMENT[label], "mesh": ",".join(meshes),
                 "failure": f"exit {p.returncode}: {p.stderr.strip()[-400:]}", "seconds": wall, "max_error": None}]
    data = json.loads(out[-1])
    rows = []
    command = "RAYON_NUM_THREADS=1 " + " ".join(["rkdms"] + cmd[1:])
    base = {"code": "rkdms", "label": f"ours ({label})", "element": OURS_ELEMENT[label], "command": command,
            "quadrature": args[args.index("--quadrature") + 1] if "--quadrature" in args else "default",
            "threads": "1", "loadavg": la}
    if case == "clamped-plate":
        for m in meshes:
            rs = [r for r in data["rows"] if r["mesh"] == m]
            if not rs:
                rows.append(dict(base, mesh=m, failure="no rows", max_error=None))
                continue
            last = rs[-1]
            vals = {"w_over_h": last["w_over_h"]}
            errs, mx = errors(case, vals)
            ok = abs(last["load"] - 375.0) < 1e-9
            rows.append(dict(base, mesh=m, dofs=last["dofs"], free_dofs=None, load=last["load"], values=vals,
                             errors=errs, max_error=mx if ok else None, seconds=last["seconds"],
                             newton_iterations=sum(r["newton_iterations"] for r in rs), steps=len(rs) - 1,
                             failure=None if ok else "did not reach qbar = 375",
                             pressure="follower" if "--follower" in args else "dead",
                             membrane_law=data.get("membrane_law"),
                             path=[{"load": r["load"], "w_over_h": r["w_over_h"], "iterations": r["newton_iterations"]} for r in rs]))
        return rows
    for run in data["runs"]:
        rs = [r for r in data["rows"] if r["mesh"] == run["mesh"] and r["basis"] == run["basis"]]
        last = rs[-1]
        if case == "hemisphere-hole":
            vals = {k: last[k] for k in ("uA", "uB", "ua_z", "ub_z", "ua_total", "ub_total")}
            vals = {"uA": vals["uA"], "uB": vals["uB"], "uA_z": vals["ua_z"], "uB_z": vals["ub_z"],
                    "uA_total": vals["ua_total"], "uB_total": vals["ub_total"]}
            done = abs(last["load"] - 400.0) < 1e-9
            path = None
        else:
            vals = {"uA": last["uA"], "uB": last["uB"], "uC": last["uC"], "uA_magnitude": last["ua_magnitude"],
                    "uB_magnitude": last["ub_magnitude"], "uC_magnitude": last["uc_magnitude"]}
            done = abs(last["load_factor"] - 1.0) < 1e-9
            path = [{"load_factor": r["load_factor"], "uA": r["uA"], "uB": r["uB"], "uC": r["uC"],
                     "iterations": r["iterations"]} for r in rs]
        errs, mx = errors(case, vals)
        row = dict(base, mesh=run["mesh"], dofs=run["dofs"], free_dofs=run["reduced_dofs"], load=last["load"],
                   values=vals, errors=errs, max_error=mx if (done and not run["failure"]) else None,
                   seconds=run["seconds"], newton_iterations=sum(r["iterations"] for r in rs), steps=run["steps"],
                   factorizations=run["times"].get("factorizations") if isinstance(run.get("times"), dict) else None,
                   failure=run["failure"])
        if path is not None:
            row["path"] = path
        rows.append(row)
    return rows


def time_to_band(rows, band=BAND):
    """Cheapest (least wall time) row whose quantities are all within the band."""
    ok = [r for r in rows if r.get("max_error") is not None and r["max_error"] <= band]
    if not ok:
        return None
    return min(ok, key=lambda r: r["seconds"])


def summarize(case, rows, band=BAND):
    labels = []
    for r in rows:
        if r["label"] not in labels:
            labels.append(r["label"])
    out = {}
    for lab in labels:
        rs = [r for r in rows if r["label"] == lab]
        best = time_to_band(rs, band)
        finished = [r for r in rs if r.get("max_error") is not None]
        out[lab] = {
            "reached": best is not None,
            "seconds": best["seconds"] if best else None,
            "mesh": best["mesh"] if best else None,
            "dofs": best.get("dofs") if best else None,
            "max_error": best["max_error"] if best else None,
            "most_expensive_run_seconds": max((r["seconds"] for r in rs), default=None),
            "smallest_error": min((r["max_error"] for r in finished), default=None),
        }
    peers = {k: v for k, v in out.items() if k.startswith("Kratos") and v["reached"]}
    best_peer = min(peers.items(), key=lambda kv: kv[1]["seconds"]) if peers else None
    ratios = {}
    for lab, v in out.items():
        if lab.startswith("Kratos"):
            continue
        if best_peer is None:
            ratios[lab] = {"ratio": None, "note": f"no peer reached the {100 * band:g} % band"}
        elif v["reached"]:
            ratios[lab] = {"ratio": v["seconds"] / best_peer[1]["seconds"], "best_peer": best_peer[0], "bound": "="}
        else:
            ratios[lab] = {"ratio": v["most_expensive_run_seconds"] / best_peer[1]["seconds"], "best_peer": best_peer[0],
                           "bound": ">", "note": f"ours did not reach the {100 * band:g} % band on the meshes run: lower bound from our most expensive mesh"}
    return out, ratios


def fmt_e(x):
    return "–" if x is None else f"{100 * x:+.2f} %"


def fmt_m(x):
    return "–" if x is None else f"{100 * x:.2f} %"


def write_md(case, rows, t1, ratios, path, mode, meta, t2=None, ratios2=None):
    qs = list(REFERENCES[case])
    lines = [f"# {case}: peer race ({mode} mode)", "",
             f"Reference: {REF_SOURCE[case]}.", "",
             f"Run {meta['started']} – {meta['finished']} on {meta['machine']}, one thread per code "
             f"(OMP_NUM_THREADS=1 for Kratos, RAYON_NUM_THREADS=1 for ours); load average "
             f"{meta['loadavg_start']:.1f} at the start, {meta['loadavg_end']:.1f} at the end.", "",
             "| code | mesh | DOFs (free) | " + " | ".join(qs) + " | max error | wall s | Newton its |",
             "|---|---|---|" + "---|" * len(qs) + "---|---|---|"]
    for r in rows:
        if "values" in r:
            cells = [f"{r['values'][q]:.4f} ({fmt_e(r['errors'][q])})" for q in qs]
        else:
            cells = ["–"] * len(qs)
        fd = r.get("free_dofs")
        dofs = f"{r.get('dofs', '–')}" + (f" ({fd})" if fd else "")
        fail = f" {r['failure']}" if r.get("failure") else ""
        lines.append(f"| {r['label']} | {r['mesh']} | {dofs} | " + " | ".join(cells) +
                     f" | {fmt_m(r.get('max_error'))} | {r['seconds']:.1f} | {r.get('newton_iterations', '–')} |{fail}")
    lines += ["", "Time to 1 % (wall time of the cheapest mesh whose quantities are all within 1 % of the reference):", "",
              "| code | time to 1 % | mesh | DOFs | max error there |", "|---|---|---|---|---|"]
    for lab, v in t1.items():
        if v["reached"]:
            lines.append(f"| {lab} | {v['seconds']:.1f} s | {v['mesh']} | {v['dofs']} | {fmt_m(v['max_error'])} |")
        else:
            lines.append(f"| {lab} | not reached (smallest error {fmt_m(v['smallest_error'])}) | – | – | – |")
    lines.append("")
    for lab, r in ratios.items():
        if r["ratio"] is None:
            lines.append(f"* {lab}: {r['note']}.")
        else:
            lines.append(f"* {lab} / best peer ({r['best_peer']}): ratio {r['bound']} {r['ratio']:.3g}"
                         + (f" ({r['note']})" if r.get("note") else "") + ".")
    if t2 is not None:
        lines += ["", "Time to 2 % (the same with a 2 % band, for cases where a code never enters 1 %):", "",
                  "| code | time to 2 % | mesh |", "|---|---|---|"]
        for lab, v in t2.items():
            lines.append(f"| {lab} | {v['seconds']:.1f} s | {v['mesh']} |" if v["reached"] else f"| {lab} | not reached | – |")
        lines.append("")
        for lab, r in ratios2.items():
            if r["ratio"] is None:
                lines.append(f"* {lab}: {r['note']}.")
            else:
                lines.append(f"* {lab} / best peer ({r['best_peer']}), 2 % band: ratio {r['bound']} {r['ratio']:.3g}.")
    lines += ["", "Ratio = our time to the band / the best peer's time to it (above 1: we are slower).", ""]
    lines += ["", f"Chart: `{case}-work-precision.svg` / `.png`. Every row with its command is in `{case}.json`.", ""]
    with open(path, "w") as f:
        f.write("\n".join(lines))


def chart(case, rows, base):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    styles = {"Kratos Q4": ("s-", "tab:blue"), "Kratos T3": ("^-", "tab:green"),
              "ours (dms)": ("o-", "tab:red"), "ours (dms-biot)": ("D--", "tab:orange")}
    labels = []
    for r in rows:
        if r["label"] not in labels:
            labels.append(r["label"])
    for lab in labels:
        pts = [(r["seconds"], r["max_error"], r["mesh"]) for r in rows
               if r["label"] == lab and r.get("max_error") is not None and r["max_error"] > 0]
        if not pts:
            continue
        m, c = styles.get(lab, ("x-", None))
        ax.loglog([p[0] for p in pts], [p[1] for p in pts], m, color=c, label=lab)
        for x, y, mesh in pts:
            ax.annotate(mesh, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7, color=c)
    ax.axhline(BAND, color="gray", lw=0.8, ls=":")
    ax.text(ax.get_xlim()[0], BAND, " 1 %", va="bottom", fontsize=8, color="gray")
    ax.set_xlabel("wall time (s), one thread")
    ax.set_ylabel("max relative error vs reference")
    ax.set_title(f"{case}: work-precision, Kratos thin corotational shells vs rkdms")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    for ext in ("svg", "png"):
        fig.savefig(f"{base}.{ext}", dpi=120)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cases", nargs="*", default=None)
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="coarse meshes (minutes)")
    g.add_argument("--smoke", action="store_true", help="the coarsest mesh of one case (default hemisphere-hole)")
    ap.add_argument("--out", default=None, help="output directory (default docs/peers; quick: docs/peers/quick; smoke: target/peers-smoke)")
    ap.add_argument("--q4", default=None, help="override the Kratos quad meshes (comma-separated N)")
    ap.add_argument("--t3", default=None, help="override the Kratos triangle meshes (comma-separated N)")
    ap.add_argument("--ours", default=None, help="override our meshes (comma-separated, as rkdms paper --meshes)")
    ap.add_argument("--no-ours", action="store_true", help="skip our runs (Kratos only)")
    ap.add_argument("--no-kratos", action="store_true", help="skip the Kratos runs (ours only)")
    a = ap.parse_args()
    mode = "smoke" if a.smoke else ("quick" if a.quick else "full")
    cases = a.cases or (["hemisphere-hole"] if a.smoke else list(PLANS))
    for c in cases:
        if c not in PLANS:
            ap.error(f"unknown case {c!r}: {', '.join(PLANS)}")
    out = a.out or {"smoke": os.path.join(ROOT, "target", "peers-smoke"), "quick": os.path.join(ROOT, "docs", "peers", "quick"),
                    "full": os.path.join(ROOT, "docs", "peers")}[mode]
    os.makedirs(out, exist_ok=True)
    summary = []
    for case in cases:
        plan = PLANS[case][mode]
        if a.q4:
            plan = dict(plan, q4=[int(x) for x in a.q4.split(",")])
        if a.t3:
            plan = dict(plan, t3=[int(x) for x in a.t3.split(",")])
        if a.ours:
            plan = dict(plan, ours=[(lab, args, a.ours.split(",")) for lab, args, _ in plan["ours"]])
        meta = {"started": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                "loadavg_start": os.getloadavg()[0], "mode": mode,
                "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
                "argv": sys.argv[1:]}
        log(f"== {case} ({mode}): load average {meta['loadavg_start']:.1f}")
        rows = []
        if not a.no_kratos:
            for el in ("q4", "t3"):
                for n in plan[el]:
                    r = run_kratos(case, el, n, [])
                    rows.append(r)
                    log(f"  Kratos {el.upper()} {r['mesh']}: " + (
                        f"{', '.join(f'{k} {v:.4f}' for k, v in r['values'].items() if k in REFERENCES[case])}, "
                        f"max error {fmt_m(r['max_error'])}, {r['seconds']:.1f} s, {r.get('newton_iterations')} Newton its"
                        if "values" in r else "") + (f" FAILED: {r['failure']}" if r.get("failure") else ""))
        if not a.no_ours:
            for lab, args, meshes in plan["ours"]:
                for r in run_ours(case, lab, args, meshes):
                    rows.append(r)
                    log(f"  ours ({lab}) {r['mesh']}: max error {fmt_m(r.get('max_error'))}, {r['seconds']:.1f} s"
                        + (f" FAILED: {r['failure']}" if r.get("failure") else ""))
        t1, ratios = summarize(case, rows)
        t2, ratios2 = summarize(case, rows, 0.02)
        meta["finished"] = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
        meta["loadavg_end"] = os.getloadavg()[0]
        doc = {"case": case, "reference": REFERENCES[case], "reference_source": REF_SOURCE[case], "band": BAND,
               "threads": 1, "run": meta, "rows": rows, "time_to_1pct": t1, "ratio_to_best_peer": ratios,
               "time_to_2pct": t2, "ratio_to_best_peer_2pct": ratios2}
        with open(os.path.join(out, f"{case}.json"), "w") as f:
            json.dump(doc, f, indent=1)
        write_md(case, rows, t1, ratios, os.path.join(out, f"{case}.md"), mode, meta, t2, ratios2)
        try:
            chart(case, rows, os.path.join(out, f"{case}-work-precision"))
        except Exception as e:  # a chart must not lose the measurements
            log(f"  warning: chart not written: {e}")
        summary.append((case, t1, ratios))
        log(f"-- {case}: time to 1 %")
        for lab, v in t1.items():
            log(f"   {lab:<18} " + (f"{v['seconds']:8.1f} s  ({v['mesh']}, max error {fmt_m(v['max_error'])})" if v["reached"]
                                    else f"not reached (smallest max error {fmt_m(v['smallest_error'])})"))
        for lab, r in ratios.items():
            log(f"   {lab} / best peer: " + ("n/a: " + r["note"] if r["ratio"] is None else
                                             f"{r['bound']} {r['ratio']:.3g} (best peer {r['best_peer']})"))
        log(f"   (2 % band: " + "; ".join(f"{lab} " + (f"{v['seconds']:.1f} s" if v["reached"] else "not reached")
                                          for lab, v in t2.items()) + ")")
    log(f"wrote {out}")


if __name__ == "__main__":
    main()
