"""Kratos thin corotational shells on rkdms' benchmark problems (issue 12, item 4: the peer race).

One model per call: `python kratos_shell.py CASE ELEMENT N [--json]`, with CASE one of
hemisphere-hole, clamped-plate, pull-out-cylinder; ELEMENT q4 (ShellThinElementCorotational3D4N)
or t3 (ShellThinElementCorotational3D3N); N the mesh size (see MESH below). Prints one JSON
object (the row of the race) on stdout; the Kratos log goes to stderr.

The problems are ours (src/cases/*.rs, ../shared/notes/benchmarks.md), node for node:
* hemisphere-hole: r = 10, h = 0.04, E = 6.825e7, nu = 0.3, quarter theta in [pi/10, pi/2],
  phi in [0, pi/2], an N x N grid uniform in (theta, phi) (our rectangle map xi = r theta,
  eta = r phi); symmetry on y = 0 and x = 0; u_z(B) = 0; P/2 = 200 outward (+x) at A = (r, 0, 0)
  and inward (-y) at B = (0, r, 0); P_max = 400 in equal load steps. uA = u_x(A), uB = -u_y(B)
  against Sze 4.067 / 8.178.
* clamped-plate: quarter [0, 10]^2, h = 1, E = 12, nu = 0 (D = 1); symmetry on x = 0 and y = 0,
  clamped on x = 10 and y = 10; uniform pressure q = qbar / 1e4 to qbar = 375 in steps of 25,
  follower (normal to the deformed surface, as docs/paper/clamped-plate.md is run with
  --follower) or dead (--dead: the consistent nodal loads of the undeformed mesh, vertical).
  w/h at the centre against 2.2507.
* pull-out-cylinder: octant of R = 4.953, L = 10.35, h = 0.094, E = 10.5e6, nu = 0.3125; map
  (R sin(s/R), y, R cos(s/R)), s in [0, pi R/2], y in [0, L/2] on an NS x NY grid (NS = N,
  NY = 2N/3 rounded, cells of aspect ~1 like our 6x4, 12x8, ...); symmetry on x = 0, z = 0 and
  y = L/2; y = 0 free; P/4 along +z at A = (0, L/2, R). Kratos has no arc length that can stop
  at a given load, so the path is followed by displacement control of w_A (the load is the
  reaction at A) in equal increments until the reaction passes P_max/4, then one Newton solve
  in load control at exactly P_max from the state interpolated between the two bracketing
  points (as our arc-length driver lands). w_A, -u_B = -u_x(B) at (R, L/2, 0), -u_C = -u_x(C)
  at (R, 0, 0) against Sze 2.768 / 4.551 / 3.269.

Symmetry plane with normal e_k: the displacement along e_k and the two rotations about the
in-plane axes are fixed (the rotation vector is a pseudovector: its normal component stays free).
Clamped: all displacements and rotations fixed. Material: LinearElasticPlaneStress2DLaw (the
corotational elements apply it to the corotated small strains: a Biot-type membrane law).
Newton: displacement criterion (relative 1e-6, absolute 1e-9), sparse LU of
LinearSolversApplication, block builder; a load step that does not converge in 30 iterations
is restored and halved.

Wall time ("seconds") runs from building the model part to the final converged level, i.e. it
excludes the Python start and the import of Kratos (both reported as "process_seconds").
"""

import argparse
import json
import math
import os
import sys
import time

T_PROCESS = time.perf_counter()

import KratosMultiphysics as KM  # noqa: E402
import KratosMultiphysics.StructuralMechanicsApplication as SMA  # noqa: E402
import KratosMultiphysics.LinearSolversApplication as LSA  # noqa: E402

ELEMENTS = {
    "q4": "ShellThinElementCorotational3D4N",
    "t3": "ShellThinElementCorotational3D3N",
}

REFERENCES = {
    "hemisphere-hole": {"uA": 4.067, "uB": 8.178},
    "clamped-plate": {"w_over_h": 2.2507},
    "pull-out-cylinder": {"uA": 2.768, "uB": 4.551, "uC": 3.269},
}


class Shell:
    """A structured shell mesh on a map (i, j) -> xyz with Kratos nodes, elements and solver."""

    def __init__(self, element, ni, nj, xyz, young, poisson, thickness):
        self.model = KM.Model()
        mp = self.model.CreateModelPart("Structure")
        mp.SetBufferSize(2)
        mp.ProcessInfo[KM.DOMAIN_SIZE] = 3
        for v in (KM.DISPLACEMENT, KM.ROTATION, KM.REACTION, KM.REACTION_MOMENT,
                  KM.POSITIVE_FACE_PRESSURE, KM.NEGATIVE_FACE_PRESSURE):
            mp.AddNodalSolutionStepVariable(v)
        self.mp = mp
        self.ni, self.nj = ni, nj
        prop = mp.GetProperties()[1]
        prop.SetValue(KM.YOUNG_MODULUS, young)
        prop.SetValue(KM.POISSON_RATIO, poisson)
        prop.SetValue(KM.THICKNESS, thickness)
        prop.SetValue(KM.DENSITY, 1.0)
        prop.SetValue(KM.CONSTITUTIVE_LAW, SMA.LinearElasticPlaneStress2DLaw())
        self.prop = prop
        self.element = element
        for j in range(nj + 1):
            for i in range(ni + 1):
                x, y, z = xyz(i, j)
                mp.CreateNewNode(self.nid(i, j), x, y, z)
        name = ELEMENTS[element]
        eid = 1
        self.cells = []
        for j in range(nj):
            for i in range(ni):
                p00, p10 = self.nid(i, j), self.nid(i + 1, j)
                p11, p01 = self.nid(i + 1, j + 1), self.nid(i, j + 1)
                if element == "q4":
                    cells = [[p00, p10, p11, p01]]
                else:  # our Diagonal::Slash split
                    cells = [[p00, p10, p11], [p00, p11, p01]]
                for c in cells:
                    mp.CreateNewElement(name, eid, c, prop)
                    self.cells.append(c)
                    eid += 1
        for comp in "XYZ":
            KM.VariableUtils().AddDof(getattr(KM, "DISPLACEMENT_" + comp), getattr(KM, "REACTION_" + comp), mp)
            KM.VariableUtils().AddDof(getattr(KM, "ROTATION_" + comp), getattr(KM, "REACTION_MOMENT_" + comp), mp)
        self.next_cond = 1
        self.point_loads = {}

    def nid(self, i, j):
        return j * (self.ni + 1) + i + 1

    def node(self, i, j):
        return self.mp.GetNode(self.nid(i, j))

    def fix(self, nodes, dofs):
        for n in nodes:
            for d in dofs:
                n.Fix(getattr(KM, d))

    def symmetry(self, nodes, normal):
        """Mirror plane with normal along `normal` ('X', 'Y' or 'Z')."""
        others = [c for c in "XYZ" if c != normal]
        self.fix(nodes, ["DISPLACEMENT_" + normal] + ["ROTATION_" + c for c in others])

    def point_load(self, node):
        c = self.mp.CreateNewCondition("PointLoadCondition3D1N", self.next_cond, [node.Id], self.prop)
        self.next_cond += 1
        self.point_loads[node.Id] = c
        return c

    def free_dofs(self):
        n = 0
        for node in self.mp.Nodes:
            for v in ("DISPLACEMENT_", "ROTATION_"):
                for c in "XYZ":
                    if not node.IsFixed(getattr(KM, v + c)):
                        n += 1
        return n

    def total_dofs(self):
        return 6 * self.mp.NumberOfNodes()

    def make_solver(self, max_iterations=30):
        linear_solver = LSA.SparseLUSolver()
        scheme = KM.ResidualBasedIncrementalUpdateStaticScheme()
        crit = KM.DisplacementCriteria(1e-6, 1e-9)
        crit.SetEchoLevel(0)
        bs = KM.ResidualBasedBlockBuilderAndSolver(linear_solver)
        s = KM.ResidualBasedNewtonRaphsonStrategy(self.mp, scheme, crit, bs, max_iterations, True, False, True)
        s.SetEchoLevel(0)
        s.Initialize()
        self.strategy = s
        self.free = self.free_dofs()  # before any displacement control fixes a DOF
        self.time = 0.0

    def save(self):
        st = {}
        for n in self.mp.Nodes:
            st[n.Id] = (list(n.GetSolutionStepValue(KM.DISPLACEMENT)), list(n.GetSolutionStepValue(KM.ROTATION)))
        return st

    def restore(self, st):
        for n in self.mp.Nodes:
            d, r = st[n.Id]
            n.SetSolutionStepValue(KM.DISPLACEMENT, 0, d)
            n.SetSolutionStepValue(KM.ROTATION, 0, r)
            n.X, n.Y, n.Z = n.X0 + d[0], n.Y0 + d[1], n.Z0 + d[2]

    def solve_level(self, set_level):
        """Advances one pseudo-time step with `set_level()` applied; returns (converged, iterations)."""
        self.time += 1.0
        self.mp.CloneTimeStep(self.time)
        set_level()
        s = self.strategy
        s.InitializeSolutionStep()
        s.Predict()
        ok = s.SolveSolutionStep()
        it = self.mp.ProcessInfo[KM.NL_ITERATION_NUMBER]
        if ok:
            s.FinalizeSolutionStep()
        return ok, it

    def u(self, node):
        return list(node.GetSolutionStepValue(KM.DISPLACEMENT))


def load_path(shell, apply, levels, on_level=None):
    """Load control through `levels` (increasing load factors), each level one step unless it
    fails (then halved, see load_path_from). Returns (list of (lambda, iterations), failure)."""
    done, lam = [], 0.0
    for lv in levels:
        d, failure = load_path_from(shell, apply, lam, lv)
        done.extend(d)
        if failure:
            return done, failure
        lam = lv
        if on_level:
            on_level(lv, sum(x[1] for x in d))
    return done, None


# ---------------------------------------------------------------- hemisphere with an 18° hole
def hemisphere(element, n, steps, pmax=400.0):
    r, h, e, nu = 10.0, 0.04, 6.825e7, 0.3
    th0, th1 = math.pi / 10, math.pi / 2

    def xyz(i, j):
        th = th0 + (th1 - th0) * i / n
        ph = 0.5 * math.pi * j / n
        return r * math.sin(th) * math.cos(ph), r * math.sin(th) * math.sin(ph), r * math.cos(th)

    s = Shell(element, n, n, xyz, e, nu, h)
    s.symmetry([s.node(i, 0) for i in range(n + 1)], "Y")  # phi = 0: plane y = 0
    s.symmetry([s.node(i, n) for i in range(n + 1)], "X")  # phi = pi/2: plane x = 0
    a, b = s.node(n, 0), s.node(n, n)
    s.fix([b], ["DISPLACEMENT_Z"])
    ca, cb = s.point_load(a), s.point_load(b)
    s.make_solver()

    def apply(lam):
        ca.SetValue(SMA.POINT_LOAD, [0.5 * pmax * lam, 0.0, 0.0])
        cb.SetValue(SMA.POINT_LOAD, [0.0, -0.5 * pmax * lam, 0.0])

    levels = [(k + 1) / steps for k in range(steps)]
    path = []

    def record(lam, it):
        path.append({"load": lam * pmax, "uA": s.u(a)[0], "uB": -s.u(b)[1], "iterations": it})
    done, failure = load_path(s, apply, levels, record)
    ua, ub = s.u(a), s.u(b)
    q = {"uA": ua[0], "uB": -ub[1], "uA_z": ua[2], "uB_z": ub[2],
         "uA_total": math.sqrt(sum(x * x for x in ua)), "uB_total": math.sqrt(sum(x * x for x in ub))}
    lam = done[-1][0] if done else 0.0
    return s, f"{n}x{n}", q, lam * pmax, done, failure, path


# ---------------------------------------------------------------- clamped plate
def clamped_plate(element, n, steps, follower=True, qbar_end=375.0):
    a = 10.0

    def xyz(i, j):
        return a * i / n, a * j / n, 0.0

    s = Shell(element, n, n, xyz, 12.0, 0.0, 1.0)
    s.symmetry([s.node(0, j) for j in range(n + 1)], "X")
    s.symmetry([s.node(i, 0) for i in range(n + 1)], "Y")
    clamped = [s.node(n, j) for j in range(n + 1)] + [s.node(i, n) for i in range(n + 1)]
    s.fix(clamped, [v + c for v in ("DISPLACEMENT_", "ROTATION_") for c in "XYZ"])
    o = s.node(0, 0)
    if follower:
        # Pressure normal to the deformed surface. The element normals point along +z
        # (counter-clockwise in x-y); a positive POSITIVE_FACE_PRESSURE pushes against the
        # normal in Kratos' convention, so the load along +z is a negative value.
        cname = "SurfaceLoadCondition3D4N" if element == "q4" else "SurfaceLoadCondition3D3N"
        conds = []
        for c in s.cells:
            conds.append(s.mp.CreateNewCondition(cname, s.next_cond, c, s.prop))
            s.next_cond += 1

        def apply(lam):
            q = lam * qbar_end / 1e4
            for node in s.mp.Nodes:
                node.SetSolutionStepValue(KM.POSITIVE_FACE_PRESSURE, 0, -q)
    else:
        # Dead load: consistent nodal forces of the undeformed flat mesh (q A / k per node).
        weights = {}
        for c in s.cells:
            pts = [s.mp.GetNode(i) for i in c]
            if len(c) == 4:
                area = (a / n) ** 2
            else:
                (x0, y0), (x1, y1), (x2, y2) = [(p.X0, p.Y0) for p in pts]
                area = 0.5 * abs((x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0))
            for i in c:
                weights[i] = weights.get(i, 0.0) + area / len(c)
        conds = {i: s.point_load(s.mp.GetNode(i)) for i in weights}

        def apply(lam):
            q = lam * qbar_end / 1e4
            for i, c in conds.items():
                c.SetValue(SMA.POINT_LOAD, [0.0, 0.0, q * weights[i]])

    s.make_solver()
    levels = [(k + 1) / steps for k in range(steps)]
    path = []

    def record(lam, it):
        path.append({"load": lam * qbar_end, "w_over_h": s.u(o)[2], "iterations": it})

    done, failure = [], None
    lam = 0.0
    for lv in levels:  # one call per level so that every level is recorded
        d, failure = load_path_from(s, apply, lam, lv)
        done.extend(d)
        if failure:
            break
        lam = lv
        record(lv, sum(x[1] for x in d))
    q = {"w_over_h": s.u(o)[2]}
    return s, f"{n}x{n}", q, lam * qbar_end, done, failure, path


def load_path_from(shell, apply, lam0, target, min_step=1e-4):
    """One load level from lam0 to target with halving (see load_path)."""
    done = []
    lam, dlam = lam0, target - lam0
    while abs(lam - target) > 1e-12:
        trial = min(target, lam + dlam)
        state = shell.save()
        ok, it = shell.solve_level(lambda: apply(trial))
        if ok:
            lam = trial
            done.append((lam, it))
        else:
            shell.restore(state)
            dlam = 0.5 * (trial - lam)
            if dlam < min_step:
                return done, f"load step failed at factor {trial:.5g} (last converged {lam:.5g})"
    return done, None


# ---------------------------------------------------------------- pull-out cylinder
def pullout_cylinder(element, n, dw):
    R, L, h, e, nu, pmax = 4.953, 10.35, 0.094, 10.5e6, 0.3125, 40000.0
    ns, ny = n, max(1, int(round(2 * n / 3)))
    smax = 0.5 * math.pi * R

    def xyz(i, j):
        s_ = smax * i / ns
        y = 0.5 * L * j / ny
        return R * math.sin(s_ / R), y, R * math.cos(s_ / R)

    s = Shell(element, ns, ny, xyz, e, nu, h)
    s.symmetry([s.node(0, j) for j in range(ny + 1)], "X")   # s = 0: plane x = 0
    s.symmetry([s.node(ns, j) for j in range(ny + 1)], "Z")  # s = pi R/2: plane z = 0
    s.symmetry([s.node(i, ny) for i in range(ns + 1)], "Y")  # y = L/2: mid-length plane
    a, b, c = s.node(0, ny), s.node(ns, ny), s.node(ns, 0)
    ca = s.point_load(a)
    s.make_solver()
    target = 0.25 * pmax

    # Displacement control of w_A: u_z(A) prescribed, the load is the reaction at A.
    a.Fix(KM.DISPLACEMENT_Z)
    ca.SetValue(SMA.POINT_LOAD, [0.0, 0.0, 0.0])
    path, done = [], []
    w, failure = 0.0, None
    prev = (0.0, s.save())
    hist = []  # (w, state) of the last two converged points, for the predictor
    step = dw
    while True:
        trial = w + step
        state = s.save()
        # Predictor: extrapolate the last increment to the new w (Kratos' static predictor
        # keeps the free DOFs where they are, which a point displacement cannot start from).
        if len(hist) >= 2:
            (w0, s0), (w1, s1) = hist[-2], hist[-1]
            t = (trial - w1) / (w1 - w0)
            pred = {k: ([d1 + t * (d1 - d0) for d0, d1 in zip(s0[k][0], s1[k][0])],
                        [r1 + t * (r1 - r0) for r0, r1 in zip(s0[k][1], s1[k][1])]) for k in s1}
        else:
            pred = {k: ([v * trial / max(w, 1e-300) if w > 0 else 0.0 for v in s_[0]],
                        [v * trial / max(w, 1e-300) if w > 0 else 0.0 for v in s_[1]]) for k, s_ in state.items()}
        s.restore(pred)

        def set_w():
            a.SetSolutionStepValue(KM.DISPLACEMENT_Z, 0, trial)
        ok, it = s.solve_level(set_w)
        if ok:
            w = trial
            force = a.GetSolutionStepValue(KM.REACTION_Z)  # the force the support puts on the shell at A
            done.append((force / target, it))
            path.append({"load_factor": force / target, "uA": w, "uB": -s.u(b)[0], "uC": -s.u(c)[0], "iterations": it})
            hist.append((w, s.save()))
            hist = hist[-2:]
            if force >= target:
                break
            if it <= 4:
                step = min(dw, step * 1.5)
        else:
            s.restore(state)
            step *= 0.5
            if step < 1e-4 * dw:
                failure = f"displacement control failed at w_A = {trial:.5g} (last converged {w:.5g})"
                break
        if w > 20.0:
            failure = "w_A above 20 without reaching P_max"
            break
    if failure is None:
        # Land on P_max in load control from the interpolated bracketing state.
        (w0, s0), (w1, s1) = hist[-2], hist[-1]
        f0 = path[-2]["load_factor"] if len(path) > 1 else 0.0
        f1 = path[-1]["load_factor"]
        t = (1.0 - f0) / (f1 - f0)
        interp = {k: ([d0 + t * (d1 - d0) for d0, d1 in zip(s0[k][0], s1[k][0])],
                      [r0 + t * (r1 - r0) for r0, r1 in zip(s0[k][1], s1[k][1])]) for k in s1}
        s.restore(interp)
        a.Free(KM.DISPLACEMENT_Z)
        ok, it = s.solve_level(lambda: ca.SetValue(SMA.POINT_LOAD, [0.0, 0.0, target]))
        if ok:
            done.append((1.0, it))
            path.append({"load_factor": 1.0, "uA": s.u(a)[2], "uB": -s.u(b)[0], "uC": -s.u(c)[0], "iterations": it})
        else:
            failure = f"landing on P_max from P/P_max = {f0:.4f} and {f1:.4f} did not converge"
    last = path[-1] if path else {"uA": float("nan"), "uB": float("nan"), "uC": float("nan"), "load_factor": 0.0}
    q = {"uA": last["uA"], "uB": last["uB"], "uC": last["uC"]}
    mag = lambda v: math.sqrt(sum(x * x for x in v))  # noqa: E731
    q.update({"uA_magnitude": mag(s.u(a)), "uB_magnitude": mag(s.u(b)), "uC_magnitude": mag(s.u(c))})
    return s, f"{ns}x{ny}", q, last["load_factor"] * pmax, done, failure, path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("case", choices=sorted(REFERENCES))
    ap.add_argument("element", choices=sorted(ELEMENTS))
    ap.add_argument("n", type=int)
    ap.add_argument("--steps", type=int, default=None, help="load steps (hemisphere 20, plate 15)")
    ap.add_argument("--dw", type=float, default=0.1, help="cylinder: w_A increment of the displacement control")
    ap.add_argument("--dead", action="store_true", help="clamped plate: dead instead of follower pressure")
    ap.add_argument("--pmax", type=float, default=400.0, help="hemisphere: final load P (validation of the linear range)")
    args = ap.parse_args()
    KM.Logger.GetDefaultOutput().SetSeverity(KM.Logger.Severity.WARNING)
    t0 = time.perf_counter()
    path = None
    extra = {}
    if args.case == "hemisphere-hole":
        steps = args.steps or 20
        s, mesh, q, load, done, failure, path = hemisphere(args.element, args.n, steps, args.pmax)
        extra = {"load_steps": steps, "control": "load"}
    elif args.case == "clamped-plate":
        steps = args.steps or 15
        s, mesh, q, load, done, failure, path = clamped_plate(args.element, args.n, steps, follower=not args.dead)
        extra = {"load_steps": steps, "control": "load", "pressure": "dead" if args.dead else "follower"}
    else:
        s, mesh, q, load, done, failure, path = pullout_cylinder(args.element, args.n, args.dw)
        extra = {"control": "displacement of w_A, then load control at P_max", "dw": args.dw}
    secs = time.perf_counter() - t0
    ref = REFERENCES[args.case]
    errs = {k: q[k] / v - 1.0 for k, v in ref.items()}
    row = {
        "code": "kratos",
        "element": ELEMENTS[args.element],
        "mesh": mesh + ("" if args.element == "q4" else "x2"),
        "dofs": s.total_dofs(),
        "free_dofs": s.free,
        "load": load,
        "values": q,
        "errors": errs,
        "max_error": max(abs(x) for x in errs.values()) if failure is None else None,
        "seconds": secs,
        "process_seconds": time.perf_counter() - T_PROCESS,
        "newton_iterations": sum(it for _, it in done),
        "steps": len(done),
        "threads": os.environ.get("OMP_NUM_THREADS"),
        "failure": failure,
        **extra,
    }
    if path is not None:
        row["path"] = path
    json.dump(row, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
