"""Prints the one-table summary of docs/peers/*.json (time to 1 % per code, ratio to the best
peer) as markdown: python bench/peers/summary.py [DIR]."""
import json
import os
import sys

d = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "docs", "peers")
print("| case | Kratos Q4 | Kratos T3 | ours (svk, default) | ours (Biot) | ours / best peer |")
print("|---|---|---|---|---|---|")
for case in ("hemisphere-hole", "clamped-plate", "clamped-plate-dead", "pull-out-cylinder"):
    p = os.path.join(d, f"{case}.json")
    if not os.path.exists(p):
        continue
    j = json.load(open(p))
    t = j["time_to_1pct"]

    def cell(lab):
        v = t.get(lab)
        if v is None:
            return "–"
        if v["reached"]:
            return f"{v['seconds']:.1f} s ({v['mesh']}, {100 * v['max_error']:.2f} %)"
        return f"not reached (best {100 * v['smallest_error']:.2f} % in {v['most_expensive_run_seconds']:.0f} s)"
    rs = []
    for lab, r in j["ratio_to_best_peer"].items():
        name = "svk" if lab == "ours (dms)" else "Biot"
        rs.append(f"{name}: " + ("no peer reached 1 %" if r["ratio"] is None else f"{r['bound']} {r['ratio']:.3g}"))
    print(f"| {case} | {cell('Kratos Q4')} | {cell('Kratos T3')} | {cell('ours (dms)')} | {cell('ours (dms-biot)')} | {'; '.join(rs)} |")
