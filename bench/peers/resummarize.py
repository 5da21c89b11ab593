"""Re-summarizes existing OUT/CASE.json files with the current race.py (markdown, chart, times to the band), without rerunning: python bench/peers/resummarize.py docs/peers/CASE.json ..."""
import json, sys, os
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import race
for f in sys.argv[1:]:
    d = json.load(open(f))
    case = d['case']; rows = d['rows']
    t1, r1 = race.summarize(case, rows); t2, r2 = race.summarize(case, rows, 0.02)
    d.update(time_to_1pct=t1, ratio_to_best_peer=r1, time_to_2pct=t2, ratio_to_best_peer_2pct=r2)
    json.dump(d, open(f, 'w'), indent=1)
    out = os.path.dirname(f)
    race.write_md(case, rows, t1, r1, os.path.join(out, f"{case}.md"), d['run']['mode'], d['run'], t2, r2)
    race.chart(case, rows, os.path.join(out, f"{case}-work-precision"))
