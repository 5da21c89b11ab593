"""Checks that the Kratos models of bench/peers/kratos_shell.py are the problems they claim to be.

    python bench/peers/validate.py [--out docs/peers]

Writes OUT/validation.json and OUT/validation.md and exits non-zero if a check fails. Checks:
1. hemisphere-hole, quad 8x8 and 16x16: the values measured earlier on this machine
   (../shared/notes/locking.md: 431 / 1631 free DOFs, uA 3.927 / 4.049, uB 7.810 / 8.129).
2. hemisphere-hole, linear range (P = 2 on the full hemisphere, one load step): the radial
   displacements of the MacNeal-Harder linear benchmark, 0.094 (same shell, same loads).
3. hemisphere-hole, the whole path: the quad on 32x32 against our 96x96x2 path
   (docs/paper/hemisphere-hole-96-deg1) at every common load level, within 2 %.
4. clamped-plate with a dead load, quad 16x16: the peer values of benchmarks.md
   (qbar 100 / 200 / 300: w/h 1.209 / 1.712 / ~2.05), and w/h 2.249-2.252 at 375 on 32x32.
5. pull-out-cylinder, quad 24x16: the snap-through lies between P/P_max 0.40 and 0.60 (Sze 2004:
   between 0.50 and 0.525; our arc length: -u_C turns back at 0.50-0.51), i.e. the path jumps
   once, -u_B jumps and -u_C turns back.
"""

import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def kratos(*args):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    p = subprocess.run([sys.executable, os.path.join(HERE, "kratos_shell.py"), *map(str, args)],
                       capture_output=True, text=True, env=env)
    lines = [l for l in p.stdout.splitlines() if l.startswith("{")]
    if p.returncode != 0 or not lines:
        raise RuntimeError(f"kratos_shell {args} failed: {p.stderr[-500:]}")
    return json.loads(lines[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "peers"))
    a = ap.parse_args()
    checks = []

    def check(name, got, expected, ok, note=""):
        checks.append({"check": name, "got": got, "expected": expected, "pass": bool(ok), "note": note})
        print(f"[{'pass' if ok else 'FAIL'}] {name}: got {got}, expected {expected} {note}", flush=True)

    # 1. Earlier measurements (locking.md).
    for n, dofs, ua, ub in ((8, 431, 3.927, 7.810), (16, 1631, 4.049, 8.129)):
        r = kratos("hemisphere-hole", "q4", n)
        got = (r["free_dofs"], round(r["values"]["uA"], 3), round(r["values"]["uB"], 3))
        check(f"hemisphere Q4 {n}x{n} vs locking.md", got, (dofs, ua, ub),
              got[0] == dofs and abs(got[1] - ua) <= 1e-3 and abs(got[2] - ub) <= 1e-3,
              f"({r['seconds']:.1f} s here, locking.md: {'0.9' if n == 8 else '5.5'} s)")

    # 2. Linear range: MacNeal-Harder 0.094 at P = 2 (1 per load point of the quarter).
    for el, n in (("q4", 16), ("q4", 32), ("t3", 32)):
        r = kratos("hemisphere-hole", el, n, "--pmax", 2, "--steps", 1)
        got = (round(r["values"]["uA"], 4), round(r["values"]["uB"], 4))
        check(f"hemisphere {el.upper()} {r['mesh']} linear range P = 2", got, "0.094 (MacNeal-Harder), |uA| = |uB| to ~1 %",
              all(abs(g / 0.094 - 1) < 0.03 for g in got))

    # 3. Whole path against ours (96x96x2, committed).
    ours = json.load(open(os.path.join(ROOT, "docs", "paper", "hemisphere-hole-96-deg1", "hemisphere-hole.json")))
    ours_path = {round(r["load"], 6): (r["uA"], r["uB"]) for r in ours["rows"] if r["load"] > 0}
    r = kratos("hemisphere-hole", "q4", 32, "--steps", 8)
    worst = 0.0
    pairs = []
    for p in r["path"]:
        key = round(p["load"], 6)
        if key in ours_path:
            oa, ob = ours_path[key]
            e = max(abs(p["uA"] / oa - 1), abs(p["uB"] / ob - 1))
            worst = max(worst, e)
            pairs.append({"P": p["load"], "kratos_q4_32": [p["uA"], p["uB"]], "ours_96": [oa, ob]})
    check("hemisphere Q4 32x32 path vs ours 96x96x2 at P = 50, 100, ..., 400", f"max relative difference {100 * worst:.2f} %",
          "< 2 %", worst < 0.02 and len(pairs) >= 4, json.dumps(pairs))

    # 4. Clamped plate, dead load (benchmarks.md's peer numbers).
    r = kratos("clamped-plate", "q4", 16, "--dead")
    at = {round(p["load"]): p["w_over_h"] for p in r["path"]}
    got = tuple(round(at[q], 3) for q in (100, 200, 300))
    check("clamped plate Q4 16x16 dead load, w/h at qbar 100/200/300", got, (1.209, 1.712, 2.05),
          abs(got[0] - 1.209) < 0.01 and abs(got[1] - 1.712) < 0.01 and abs(got[2] - 2.05) < 0.02)
    r = kratos("clamped-plate", "q4", 32, "--dead")
    w = r["values"]["w_over_h"]
    check("clamped plate Q4 32x32 dead load, w/h at qbar 375", round(w, 4), "2.249-2.252 (benchmarks.md)",
          2.247 <= w <= 2.254)
    rf = kratos("clamped-plate", "q4", 32)
    check("clamped plate Q4 32x32 follower load, w/h at qbar 375 (for the record)", round(rf["values"]["w_over_h"], 4),
          "> the dead-load value", rf["values"]["w_over_h"] > w,
          "benchmarks.md's 2.249-2.252 are dead-load runs; the race's clamped-plate case is follower, clamped-plate-dead dead")

    # 5. Cylinder snap-through.
    r = kratos("pull-out-cylinder", "q4", 24)
    path = [p for p in r["path"] if p["load_factor"] < 0.999]
    i = max(range(len(path)), key=lambda k: path[k]["uC"])
    jumps = [(path[k + 1]["uB"] - path[k]["uB"], k) for k in range(len(path) - 1)]
    j = max(jumps)[1]
    lam_c, lam_b = path[i]["load_factor"], (path[j]["load_factor"], path[j + 1]["load_factor"])
    check("cylinder Q4 24x16: -u_C turns back / -u_B jumps at P/P_max",
          f"-u_C max at {lam_c:.3f}; largest -u_B increment between {lam_b[0]:.3f} and {lam_b[1]:.3f}",
          "within 0.40-0.60 (Sze: 0.50-0.525)", 0.4 <= lam_c <= 0.6 and 0.4 <= lam_b[0] <= 0.6,
          f"displacement control, w_A increments {r.get('dw')}")

    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "validation.json"), "w") as f:
        json.dump(checks, f, indent=1)
    with open(os.path.join(a.out, "validation.md"), "w") as f:
        f.write("# Validation of the Kratos models (`python bench/peers/validate.py`)\n\n| check | got | expected | |\n|---|---|---|---|\n")
        for c in checks:
            f.write(f"| {c['check']} | {c['got']} | {c['expected']} | {'pass' if c['pass'] else 'FAIL'} |\n")
        f.write("\nDetails (paths compared) in `validation.json`.\n")
    sys.exit(0 if all(c["pass"] for c in checks) else 1)


if __name__ == "__main__":
    main()
