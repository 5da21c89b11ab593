#!/usr/bin/env python3
"""Plain against mixed-integration-point Newton (`newton.mixed_tangent`) on the shipped static
scenes with the projected curvature and the Regge membrane strain: factorizations, residuals,
the last level's probes, and CPU seconds of each run (one thread).

    python3 scripts/mixed_tangent_compare.py [--rkdms target/release/rkdms] [SCENE ...]

Writes nothing into the repository: scene copies and outputs go to a temporary directory.
"""
import argparse, json, os, subprocess, sys, tempfile

SCENES = ['hemisphere_hole', 'hemisphere_tri', 'pullout_cylinder', 'clamped_plate',
          'strip_rollup', 'cantilever_end_shear', 'plate_edge_lift']

def probe_values(level):
    out = []
    for p in level['probes']:
        v = p.get('along', p.get('value'))
        out.append(v if isinstance(v, (int, float)) else p.get('u'))
    return out

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--rkdms', default='target/release/rkdms')
    ap.add_argument('scenes', nargs='*', default=SCENES)
    a = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    exe = os.path.abspath(a.rkdms)
    tmp = tempfile.mkdtemp(prefix='rkdms_mixed_')
    print('| scene | plain factorizations | mixed factorizations | ratio | plain CPU s | mixed CPU s | largest probe difference (rel.) |')
    print('|---|---|---|---|---|---|---|')
    for sc in a.scenes:
        d = json.load(open(os.path.join(root, 'scenes', sc + '.json')))
        d['basis'] = dict(d.get('basis') or {}, quadrature='proj1-deg2', membrane_strain='regge1')
        d.pop('output', None)
        res = {}
        for mip in (False, True):
            e = json.loads(json.dumps(d))
            e['newton'] = dict(e.get('newton') or {}, mixed_tangent=mip)
            fn = os.path.join(tmp, f'{sc}_{int(mip)}.json')
            json.dump(e, open(fn, 'w'))
            t0 = os.times()
            p = subprocess.run([exe, 'run', fn, '--json', '--quiet', '--out', os.path.join(tmp, f'o_{sc}_{int(mip)}')],
                               capture_output=True, text=True, cwd=os.path.join(root, 'scenes'),
                               env=dict(os.environ, RAYON_NUM_THREADS='1'))
            t1 = os.times()
            if p.returncode != 0:
                sys.exit(f'{sc}: {p.stderr.strip()}')
            s = json.loads(p.stdout.strip().splitlines()[-1])
            res[mip] = (s['factorizations'], t1.children_user - t0.children_user,
                        probe_values(s['levels'][-1]), s['levels'][-1]['lambda'])
        (f0, c0, p0, l0), (f1, c1, p1, l1) = res[False], res[True]
        def flat(v):
            return [x for y in v for x in (y if isinstance(y, list) else [y])]
        q0, q1 = flat(p0), flat(p1)
        scale = max([abs(x) for x in q0] + [1e-300])
        diff = max([abs(x - y) for x, y in zip(q0, q1)] + [0.0]) / scale
        same_end = '' if l0 == l1 else f' (ends {l0} / {l1})'
        print(f'| {sc} | {f0} | {f1} | {f0 / f1:.2f} | {c0:.2f} | {c1:.2f} | {diff:.1e}{same_end} |', flush=True)

if __name__ == '__main__':
    main()
