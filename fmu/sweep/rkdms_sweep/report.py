"""The summary of a sweep: summary.csv (exact values, repr), summary.md, and SVG charts (the final
value of each output against each parameter, one line per value of the other parameters; for two
parameters a heat map per output). The charts are plain SVG written here: no plotting package."""
import csv
import html
import math
import os


def _rows(spec, store):
    rows = []
    for pid, params in spec.points:
        r = store.record(pid) or {"status": "missing", "message": "no record"}
        row = {"id": pid, **params, "status": r["status"], "elapsed_s": r.get("elapsed")}
        fin = r.get("final") or {}
        if r["status"] == "ok":
            s = store.series(pid)
            for o in spec.outputs:
                row[o] = fin[o]
                row[o + ".min"] = float(s[o].min())
                row[o + ".max"] = float(s[o].max())
        row["message"] = r.get("message", "")
        rows.append(row)
    return rows


def write(spec, store):
    """Writes summary.csv, summary.md and charts/ into the store's directory; returns the rows."""
    rows = _rows(spec, store)
    cols = ["id", *spec.names, "status", "elapsed_s"]
    for o in spec.outputs:
        cols += [o, o + ".min", o + ".max"]
    cols.append("message")
    with open(os.path.join(store.out, "summary.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else ("" if v is None else v)) for k, v in r.items()})
    _markdown(spec, rows, os.path.join(store.out, "summary.md"))
    charts = os.path.join(store.out, "charts")
    os.makedirs(charts, exist_ok=True)
    for o in spec.outputs:
        for p in spec.names:
            if len(spec.values[p]) > 1 and _numeric(spec.values[p]):
                _line_chart(spec, rows, o, p, os.path.join(charts, f"{_safe(o)}_vs_{p}.svg"))
        if len(spec.names) == 2:
            _heat_map(spec, rows, o, os.path.join(charts, f"{_safe(o)}_heatmap.svg"))
    return rows


def _safe(name):
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def _numeric(vals):
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)


def _g(v, d=6):
    return "" if v is None else (f"{v:.{d}g}" if isinstance(v, float) else str(v))


def _markdown(spec, rows, path):
    ok = sum(1 for r in rows if r["status"] == "ok")
    head = ["id", *spec.names, "status", *[f"{o} (t = {spec.stop_time:g} s)" for o in spec.outputs], "message"]
    lines = [f"# Sweep summary: {ok} of {len(rows)} points ok", "",
             f"FMU `{os.path.basename(spec.fmu)}`, stop time {spec.stop_time:g} s, communication step {spec.step:g} s, "
             f"fixed start values {spec.fixed or 'none'}.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [str(r["id"]), *[_g(r[p]) for p in spec.names], r["status"],
                 *[_g(r.get(o)) for o in spec.outputs], (r.get("message") or "").replace("|", "\\|")]
        lines.append("| " + " | ".join(cells) + " |")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


# ------------------------------------------------------------------ SVG

PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"]
W, H, L, R, T, B = 640, 420, 80, 170, 40, 50


def _ticks(lo, hi, n=5):
    if lo == hi:
        lo, hi = lo - (abs(lo) or 1) * 0.05, hi + (abs(hi) or 1) * 0.05
    raw = (hi - lo) / n
    mag = 10 ** math.floor(math.log10(raw))
    step = min((s * mag for s in (1, 2, 2.5, 5, 10) if s * mag >= raw), default=10 * mag)
    a = math.floor(lo / step) * step
    b = math.ceil(hi / step) * step
    ticks = [a + i * step for i in range(int(round((b - a) / step)) + 1)]
    return a, b, ticks


def _svg(body, title):
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" '
            f'font-family="DejaVu Sans, sans-serif" font-size="12">\n<rect width="100%" height="100%" fill="white"/>\n'
            f'<text x="{W / 2}" y="22" text-anchor="middle" font-size="14">{html.escape(title)}</text>\n'
            + "\n".join(body) + "\n</svg>\n")


def _line_chart(spec, rows, out, param, path):
    others = [p for p in spec.names if p != param]
    groups = {}
    for r in rows:
        key = tuple(r[p] for p in others)
        groups.setdefault(key, []).append(r)
    pts = [(r[param], r[out]) for r in rows if r["status"] == "ok"]
    xs = spec.values[param]
    x0, x1, xt = _ticks(min(xs), max(xs))
    ys = [y for _, y in pts]
    y0, y1, yt = _ticks(min(ys), max(ys)) if ys else (0.0, 1.0, [0.0, 1.0])
    pw, ph = W - L - R, H - T - B
    X = lambda x: L + (x - x0) / (x1 - x0) * pw  # noqa: E731
    Y = lambda y: T + ph - (y - y0) / (y1 - y0) * ph  # noqa: E731
    body = [f'<rect x="{L}" y="{T}" width="{pw}" height="{ph}" fill="none" stroke="#444"/>']
    for t in xt:
        body.append(f'<line x1="{X(t):.1f}" y1="{T + ph}" x2="{X(t):.1f}" y2="{T + ph + 5}" stroke="#444"/>'
                    f'<text x="{X(t):.1f}" y="{T + ph + 18}" text-anchor="middle">{t:.4g}</text>')
    for t in yt:
        body.append(f'<line x1="{L - 5}" y1="{Y(t):.1f}" x2="{L + pw}" y2="{Y(t):.1f}" stroke="#ddd"/>'
                    f'<text x="{L - 8}" y="{Y(t) + 4:.1f}" text-anchor="end">{t:.5g}</text>')
    body.append(f'<text x="{L + pw / 2}" y="{H - 8}" text-anchor="middle">{html.escape(param)}</text>')
    body.append(f'<text x="16" y="{T + ph / 2}" text-anchor="middle" transform="rotate(-90 16 {T + ph / 2})">'
                f'{html.escape(out)} at t = {spec.stop_time:g} s</text>')
    for i, (key, rs) in enumerate(groups.items()):
        c = PALETTE[i % len(PALETTE)]
        good = sorted((r[param], r[out]) for r in rs if r["status"] == "ok")
        if len(good) > 1:
            body.append(f'<polyline fill="none" stroke="{c}" stroke-width="1.5" points="'
                        + " ".join(f"{X(x):.1f},{Y(y):.1f}" for x, y in good) + '"/>')
        for x, y in good:
            body.append(f'<circle cx="{X(x):.1f}" cy="{Y(y):.1f}" r="3" fill="{c}"/>')
        for r in rs:
            if r["status"] != "ok":   # a failed point: a cross on the axis
                body.append(f'<text x="{X(r[param]):.1f}" y="{T + ph - 4}" text-anchor="middle" fill="{c}">×</text>')
        if others and i < 16:
            label = ", ".join(f"{p} = {_g(v, 4)}" for p, v in zip(others, key))
            ly = T + 10 + 16 * i
            body.append(f'<line x1="{L + pw + 10}" y1="{ly}" x2="{L + pw + 28}" y2="{ly}" stroke="{c}" stroke-width="2"/>'
                        f'<text x="{L + pw + 32}" y="{ly + 4}" font-size="10">{html.escape(label)}</text>')
    with open(path, "w") as f:
        f.write(_svg(body, f"{out} against {param}"))


_CMAP = [(0.267, 0.005, 0.329), (0.229, 0.322, 0.546), (0.128, 0.567, 0.551), (0.369, 0.789, 0.383), (0.993, 0.906, 0.144)]


def _color(u):
    u = min(max(u, 0.0), 1.0) * (len(_CMAP) - 1)
    i = min(int(u), len(_CMAP) - 2)
    f = u - i
    c = [a + (b - a) * f for a, b in zip(_CMAP[i], _CMAP[i + 1])]
    return "#" + "".join(f"{int(round(255 * v)):02x}" for v in c), sum(c) / 3


def _heat_map(spec, rows, out, path):
    px, py = spec.names          # columns: first parameter, rows: second
    xs, ys = spec.values[px], spec.values[py]
    cell = {(r[px], r[py]): r for r in rows}
    vals = [r[out] for r in rows if r["status"] == "ok"]
    lo, hi = (min(vals), max(vals)) if vals else (0.0, 1.0)
    pw, ph = W - L - R, H - T - B
    cw, chh = pw / len(xs), ph / len(ys)
    body = []
    for i, x in enumerate(xs):
        body.append(f'<text x="{L + (i + 0.5) * cw:.1f}" y="{T + ph + 18}" text-anchor="middle">{_g(x, 4)}</text>')
        for j, y in enumerate(ys):
            r = cell[(x, y)]
            yy = T + ph - (j + 1) * chh
            if r["status"] == "ok":
                fill, lum = _color((r[out] - lo) / (hi - lo) if hi > lo else 0.5)
                txt, tc = f"{r[out]:.5g}", ("black" if lum > 0.5 else "white")
            else:
                fill, txt, tc = "#bbbbbb", "failed", "black"
            body.append(f'<rect x="{L + i * cw:.1f}" y="{yy:.1f}" width="{cw:.1f}" height="{chh:.1f}" fill="{fill}" stroke="white"/>'
                        f'<text x="{L + (i + 0.5) * cw:.1f}" y="{yy + chh / 2 + 4:.1f}" text-anchor="middle" font-size="10" fill="{tc}">{txt}</text>')
    for j, y in enumerate(ys):
        body.append(f'<text x="{L - 6}" y="{T + ph - (j + 0.5) * chh + 4:.1f}" text-anchor="end">{_g(y, 4)}</text>')
    body.append(f'<text x="{L + pw / 2}" y="{H - 8}" text-anchor="middle">{html.escape(px)}</text>')
    body.append(f'<text x="16" y="{T + ph / 2}" text-anchor="middle" transform="rotate(-90 16 {T + ph / 2})">{html.escape(py)}</text>')
    bx, n = L + pw + 30, 40
    for k in range(n):
        fill, _ = _color(k / (n - 1))
        body.append(f'<rect x="{bx}" y="{T + ph - (k + 1) * ph / n:.1f}" width="18" height="{ph / n + 0.5:.1f}" fill="{fill}"/>')
    body.append(f'<text x="{bx + 24}" y="{T + ph}" font-size="10">{lo:.5g}</text>'
                f'<text x="{bx + 24}" y="{T + 10}" font-size="10">{hi:.5g}</text>')
    with open(path, "w") as f:
        f.write(_svg(body, f"{out} at t = {spec.stop_time:g} s"))
