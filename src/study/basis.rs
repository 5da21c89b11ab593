//! `rkdms study basis`: the measurements that choose the default basis, knot offset and
//! quadrature (issue 2). Every number comes from the code paths the solvers use.
//!
//! Part 1, properties (unit square, n × n × 2): partition-of-unity error, cond(D) (RKDMS), slope
//! jump across mesh edges, membrane and bending patch-test residuals of the quadrature, spurious
//! zero-energy modes of a free plate, support size and evaluation cost per quadrature point.
//! Part 2, problems with exact answers, over a mesh sequence: simply supported and clamped square
//! plates under uniform load (centre deflection) and the plate with a hole (L² stress error).

use crate::basis::table::BasisTable;
use crate::basis::{Basis, BasisPoint, evaluate};
use crate::error::{Error, Result};
use crate::geom::Vec2;
use crate::linalg::{generalized_eigenvalues_dense, sparse_matvec, sparse_to_dense};
use crate::mesh::Mesh;
use crate::mesh::generate::{Diagonal, plate_with_hole_structured, rectangle};
use crate::plate::exact::{CLAMPED_SQUARE_CENTRE, Kirsch, navier_uniform};
use crate::plate::kirchhoff::{self, BcMethod, Support};
use crate::plate::membrane::{self, Identity, MappedTable, PlaneStress};
use crate::quadrature::Rule;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Which basis a study row uses.
pub use crate::shell::discretisation::{BasisKind, Built, Config};

/// JSON writes non-finite numbers as `null`; read them back as NaN.
fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Measured properties of one configuration on the unit square.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PropertyRow {
    pub basis: BasisKind,
    #[serde(deserialize_with = "f64_or_nan")]
    pub offset: f64,
    pub quadrature: String,
    pub n: usize,
    pub dofs: usize,
    /// max |Σ N − 1| (with h |Σ ∇N| and h² |Σ ∇²N|) over random, vertex, edge and knot-line points.
    #[serde(deserialize_with = "f64_or_nan")]
    pub pu_error: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub pu_grad_error: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub pu_hess_error: f64,
    /// cond(D) over the quadrature points (RKDMS; null otherwise).
    pub cond_max: Option<f64>,
    pub cond_median: Option<f64>,
    /// RKDMS only: fraction of the quadrature points where Φ equals the P2 Lagrange basis of the
    /// element (|Φ − φ_P2| ≤ 1e-10 for all its functions), and max |Φ − φ_P2| elsewhere.
    #[serde(default)]
    pub rk_p2_fraction: Option<f64>,
    #[serde(default)]
    pub rk_p2_max_dev: Option<f64>,
    /// h · max |[∇u]| across interior edges at ε = 1e-6 h, random coefficients in [−½, ½].
    #[serde(deserialize_with = "f64_or_nan")]
    pub slope_jump: f64,
    /// Interior-row residual of K c for an exactly represented linear displacement (membrane)
    /// and quadratic deflection (bending), relative to Σ |K_ij c_j|: 0 means the patch test passes.
    #[serde(deserialize_with = "f64_or_nan")]
    pub patch_membrane: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub patch_bending: f64,
    /// Free plate: eigenvalues below 1 of K φ = λ M φ (exactly 3 for a sound C¹ basis) and λ₄.
    pub zero_modes: Option<usize>,
    pub lambda4: Option<f64>,
    #[serde(deserialize_with = "f64_or_nan")]
    pub points_per_element: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub support_mean: f64,
    pub support_max: usize,
    /// Wall time of the basis table per quadrature point (values + gradients + Hessians), ns.
    #[serde(deserialize_with = "f64_or_nan")]
    pub ns_per_point: f64,
    pub error: Option<String>,
}

/// One solve of a problem with an exact answer.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ProblemRow {
    pub basis: BasisKind,
    pub offset: f64,
    pub quadrature: String,
    /// `ss-plate`, `clamped-plate` or `plate-hole`.
    pub problem: String,
    pub n: usize,
    pub dofs: usize,
    pub h: f64,
    /// Relative error of the headline quantity (centre deflection; L² stress error for the hole).
    pub error: Option<f64>,
    /// Convergence rate against the previous mesh of the same configuration.
    pub rate: Option<f64>,
    pub value: Option<f64>,
    pub reference: f64,
    pub seconds: f64,
    pub failure: Option<String>,
    /// The configuration's measured properties from the property sweep (see [`PropertyRow`]),
    /// repeated here so every row carries its own evidence.
    #[serde(default)]
    pub pu_error: Option<f64>,
    #[serde(default)]
    pub cond_max: Option<f64>,
    #[serde(default)]
    pub slope_jump: Option<f64>,
    #[serde(default)]
    pub patch_membrane: Option<f64>,
    #[serde(default)]
    pub patch_bending: Option<f64>,
    #[serde(default)]
    pub zero_modes: Option<usize>,
    #[serde(default)]
    pub ns_per_point: Option<f64>,
}

/// The chosen default and why.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DefaultChoice {
    pub basis: BasisKind,
    pub offset: f64,
    pub quadrature: String,
    pub reason: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StudyReport {
    pub properties: Vec<PropertyRow>,
    pub rows: Vec<ProblemRow>,
    pub default: DefaultChoice,
}

/// Sizes of the study.
#[derive(Clone, Debug)]
pub struct StudyOptions {
    pub offsets: Vec<f64>,
    pub rules: Vec<Rule>,
    /// Mesh for the property sweep (free plate uses min(n, 8)).
    pub property_n: usize,
    /// Mesh sequence for the problems.
    pub problem_ns: Vec<usize>,
    /// Configurations run over the whole mesh sequence (the others only on `property_n`).
    pub convergence_configs: Vec<Config>,
}

impl StudyOptions {
    pub fn full() -> StudyOptions {
        let r = |s: &str| s.parse::<Rule>().unwrap();
        StudyOptions {
            offsets: vec![0.01, 0.02, 0.04, 0.08, 0.15, 0.25, 0.40],
            rules: vec![
                r("paper"),
                r("gauss-deg6"),
                r("sub4-deg5"),
                r("sub8-deg5"),
                r("cells-deg1"),
                r("cells-deg2"),
                r("cells-deg4"),
            ],
            property_n: 8,
            problem_ns: vec![4, 8, 16, 32],
            convergence_configs: default_convergence_configs(),
        }
    }
    pub fn quick() -> StudyOptions {
        let r = |s: &str| s.parse::<Rule>().unwrap();
        StudyOptions {
            offsets: vec![0.08, 0.40],
            rules: vec![r("paper"), r("cells-deg2")],
            property_n: 4,
            problem_ns: vec![4, 8],
            convergence_configs: vec![
                Config::new(BasisKind::Rkdms, 0.08, "paper"),
                Config::new(BasisKind::Dms, 0.40, "cells-deg2"),
            ],
        }
    }
}

fn default_convergence_configs() -> Vec<Config> {
    let c = Config::new;
    vec![
        // The paper's configurations.
        c(BasisKind::Rkdms, 0.08, "paper"),
        c(BasisKind::Dms, 0.08, "paper"),
        c(BasisKind::Bezier, 0.0, "paper"),
        // RKDMS with a fine rule.
        c(BasisKind::Rkdms, 0.08, "sub8-deg5"),
        c(BasisKind::Rkdms, 0.25, "sub8-deg5"),
        // Plain DMS with exact cell integration across offsets.
        c(BasisKind::Dms, 0.08, "cells-deg2"),
        c(BasisKind::Dms, 0.15, "cells-deg2"),
        c(BasisKind::Dms, 0.25, "cells-deg2"),
        c(BasisKind::Dms, 0.40, "cells-deg1"),
        c(BasisKind::Dms, 0.40, "cells-deg2"),
        c(BasisKind::Dms, 0.40, "cells-deg4"),
        c(BasisKind::Dms, 0.40, "sub8-deg5"),
    ]
}

fn unit_square(n: usize) -> Result<Mesh> {
    rectangle(n, n, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash)
}

use crate::rng::SplitMix64 as Rng;

/// Partition-of-unity errors (value, h·gradient, h²·Hessian) at random, vertex, edge-midpoint and
/// knot-line points of every triangle. RKDMS is sampled strictly inside triangles.
pub fn partition_of_unity_error(basis: &dyn Basis) -> Result<(f64, f64, f64)> {
    let mesh = basis.mesh();
    let h = mesh.max_edge_length();
    let ones = vec![1.0; mesh.num_nodes()];
    let mut rng = Rng(17);
    let mut bp = BasisPoint::default();
    let (mut e0, mut e1, mut e2) = (0.0f64, 0.0f64, 0.0f64);
    let on_edges = basis.evaluable_on_edges();
    for t in 0..mesh.num_triangles() {
        let [a, b, c] = mesh.triangle_points(t);
        let g = (a + b + c) / 3.0;
        let mut pts = Vec::new();
        for _ in 0..6 {
            let (u, v) = (rng.next_f64(), rng.next_f64());
            let (u, v) = if u + v > 1.0 {
                (1.0 - u, 1.0 - v)
            } else {
                (u, v)
            };
            pts.push(a + u * (b - a) + v * (c - a));
        }
        if on_edges {
            pts.extend([a, b, c, 0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)]);
            for s in basis.break_segments(t).iter().take(20) {
                let p = s[0] + rng.next_f64() * (s[1] - s[0]);
                let (l, _) = crate::geom::barycentric(&p, &[a, b, c]);
                if l.iter().all(|&x| x >= 0.0) {
                    pts.push(p);
                }
            }
        } else {
            // Keep RKDMS away from edges (its moment matrix is singular there).
            for p in pts.iter_mut() {
                *p = g + 0.9 * (*p - g);
            }
        }
        for p in pts {
            basis.eval(t, &p, &mut bp)?;
            let (v, gr, hs) = bp.interpolate(&ones);
            e0 = e0.max((v - 1.0).abs());
            e1 = e1.max(h * gr[0].abs().max(gr[1].abs()));
            e2 = e2.max(h * h * hs[0].abs().max(hs[1].abs()).max(hs[2].abs()));
        }
    }
    Ok((e0, e1, e2))
}

/// h · max |[∇u]| across interior edges at distance ε·h on both sides, for random coefficients.
pub fn slope_jump(basis: &dyn Basis, eps: f64) -> Result<f64> {
    let mesh = basis.mesh();
    let h = mesh.max_edge_length();
    let mut rng = Rng(5);
    let c: Vec<f64> = (0..mesh.num_nodes())
        .map(|_| rng.next_f64() - 0.5)
        .collect();
    let mut bp = BasisPoint::default();
    let mut worst = 0.0f64;
    for e in 0..mesh.num_edges() {
        let [t1, t2] = mesh.edge_tris[e];
        if t2 == crate::mesh::NONE {
            continue;
        }
        let [a, b] = mesh.edges[e].map(|v| mesh.vertices[v as usize]);
        let tan = (b - a).normalize();
        let nrm = Vec2::new(-tan.y, tan.x);
        for k in 0..2 {
            let s = 0.2 + 0.6 * (k as f64 + rng.next_f64()) / 2.0;
            let x = a + s * (b - a);
            let mut g = [[0.0; 2]; 2];
            for (i, t) in [t1 as usize, t2 as usize].into_iter().enumerate() {
                let [p0, p1, p2] = mesh.triangle_points(t);
                let cen = (p0 + p1 + p2) / 3.0;
                let side = if nrm.dot(&(cen - x)) > 0.0 { 1.0 } else { -1.0 };
                basis.eval(t, &(x + side * eps * h * nrm), &mut bp)?;
                g[i] = bp.interpolate(&c).1;
            }
            worst =
                worst.max(h * ((g[0][0] - g[1][0]).powi(2) + (g[0][1] - g[1][1]).powi(2)).sqrt());
        }
    }
    Ok(worst)
}

/// Fraction of table points where the basis equals the element's P2 Lagrange functions, and the
/// largest deviation at the other points.
pub fn p2_agreement(mesh: &Mesh, table: &BasisTable) -> (f64, f64) {
    let (mut same, mut dev) = (0usize, 0.0f64);
    for t in 0..mesh.num_triangles() {
        let nodes = mesh.triangle_nodes(t);
        let w = mesh.triangle_points(t);
        for q in table.points_of(t) {
            let (l, _) = crate::geom::barycentric(&table.qp_pos[q], &w);
            let p2 = [
                l[0] * (2.0 * l[0] - 1.0),
                l[1] * (2.0 * l[1] - 1.0),
                l[2] * (2.0 * l[2] - 1.0),
                4.0 * l[0] * l[1],
                4.0 * l[1] * l[2],
                4.0 * l[2] * l[0],
            ];
            let mut worst = 0.0f64;
            let mut seen = [false; 6];
            for i in table.functions_at(q) {
                match nodes.iter().position(|&n| n == table.node[i]) {
                    Some(k) => {
                        seen[k] = true;
                        worst = worst.max((table.value[i] - p2[k]).abs());
                    }
                    None => worst = worst.max(table.value[i].abs()),
                }
            }
            for k in 0..6 {
                if !seen[k] {
                    worst = worst.max(p2[k].abs());
                }
            }
            if worst <= 1e-10 {
                same += 1;
            } else {
                dev = dev.max(worst);
            }
        }
    }
    (same as f64 / table.num_points().max(1) as f64, dev)
}

/// Nodes whose functions vanish with their gradients on the boundary: every vertex of every
/// triangle containing the node is an interior vertex.
fn interior_nodes(mesh: &Mesh) -> Vec<bool> {
    let nv = mesh.num_vertices();
    let mut ok = vec![true; mesh.num_nodes()];
    for t in 0..mesh.num_triangles() {
        let touches = mesh.triangles[t]
            .iter()
            .any(|&v| mesh.vertex_on_boundary[v as usize]);
        if touches {
            for (k, &n) in mesh.triangle_nodes(t).iter().enumerate() {
                let _ = k;
                ok[n as usize] = false;
            }
            // Vertex functions are supported on the whole star: mark the star's vertices too.
            for &v in &mesh.triangles[t] {
                ok[v as usize] = false;
            }
        }
    }
    // A vertex node is interior only if its whole star avoids the boundary.
    for v in 0..nv {
        if mesh.vertex_triangles(v).iter().any(|&t| {
            mesh.triangles[t as usize]
                .iter()
                .any(|&w| mesh.vertex_on_boundary[w as usize])
        }) {
            ok[v] = false;
        }
    }
    ok
}

/// Max over interior rows b of |(K c)_b| / Σ_j |K_bj c_j| (0 if the quadrature passes the test).
fn row_residual(
    k: faer::sparse::SparseColMatRef<'_, usize, f64>,
    c: &[f64],
    rows: &[bool],
    dpn: usize,
) -> f64 {
    let n = c.len();
    let mut kc = vec![0.0; n];
    sparse_matvec(k, c, &mut kc);
    let abs_c: Vec<f64> = c.iter().map(|x| x.abs()).collect();
    // Σ_j |K_bj| |c_j|
    let mut scale = vec![0.0; n];
    for j in 0..n {
        let r = k.symbolic().row_idx_of_col_raw(j);
        for (&i, &v) in r.iter().zip(k.val_of_col(j)) {
            scale[i] += v.abs() * abs_c[j];
        }
    }
    let mut worst = 0.0f64;
    for (b, &inside) in rows.iter().enumerate() {
        if !inside {
            continue;
        }
        for comp in 0..dpn {
            let i = b * dpn + comp;
            if scale[i] > 0.0 {
                worst = worst.max(kc[i].abs() / scale[i]);
            }
        }
    }
    worst
}

/// Patch-test residuals (membrane, bending) of a basis table on a flat identity-mapped mesh.
pub fn patch_residuals(basis: &dyn Basis, table: &BasisTable) -> Result<(f64, f64)> {
    let mesh = basis.mesh();
    let n = mesh.num_nodes();
    let inside = interior_nodes(mesh);
    // Membrane: u = (0.3 + 0.7x − 0.2y, −0.1 + 0.4x + 0.9y).
    let mat = PlaneStress::new(1.0, 0.3)?;
    let mt = MappedTable::new(table, &Identity)?;
    let km = membrane::stiffness(table, &mt, n, mat)?;
    let cx =
        basis.quasi_interpolate(&|p: &Vec2| (0.3 + 0.7 * p.x - 0.2 * p.y, [0.7, -0.2], [0.0; 3]));
    let cy =
        basis.quasi_interpolate(&|p: &Vec2| (-0.1 + 0.4 * p.x + 0.9 * p.y, [0.4, 0.9], [0.0; 3]));
    let c: Vec<f64> = (0..2 * n)
        .map(|i| if i % 2 == 0 { cx[i / 2] } else { cy[i / 2] })
        .collect();
    let rm = row_residual(km.matrix(), &c, &inside, 2);
    // Bending: w = x² + 0.5 xy + 2 y² − x + 0.2.
    let kb = kirchhoff::bending_matrix(table, n, 1.0, 0.3)?;
    let cw = basis.quasi_interpolate(&|p: &Vec2| {
        (
            p.x * p.x + 0.5 * p.x * p.y + 2.0 * p.y * p.y - p.x + 0.2,
            [2.0 * p.x + 0.5 * p.y - 1.0, 0.5 * p.x + 4.0 * p.y],
            [2.0, 0.5, 4.0],
        )
    });
    let rb = row_residual(kb.matrix(), &cw, &inside, 1);
    Ok((rm, rb))
}

/// Free-plate spectrum: eigenvalues of K φ = λ M φ with K the bending form (ν = 0) and M the
/// Gram matrix, no boundary conditions. Returns (count below 1, λ₄).
/// `mass_table` integrates the Gram matrix (degree-4 integrand on cells) so that only the
/// stiffness quadrature is under test.
pub fn free_plate_modes(
    basis: &dyn Basis,
    table: &BasisTable,
    mass_table: &BasisTable,
) -> Result<(usize, f64)> {
    let n = basis.num_functions();
    let k = kirchhoff::bending_matrix(table, n, 1.0, 0.0)?;
    let m = kirchhoff::mass_matrix(mass_table, n)?;
    let kd = sparse_to_dense(k.matrix());
    let md = sparse_to_dense(m.matrix());
    let ev = generalized_eigenvalues_dense(&kd, &md)?;
    Ok((
        ev.iter().filter(|&&l| l < 1.0).count(),
        ev.get(3).copied().unwrap_or(f64::NAN),
    ))
}

fn properties(cfg: &Config, n: usize) -> PropertyRow {
    let mut row = PropertyRow {
        basis: cfg.basis,
        offset: cfg.offset,
        quadrature: cfg.quadrature.to_string(),
        n,
        dofs: 0,
        pu_error: f64::NAN,
        pu_grad_error: f64::NAN,
        pu_hess_error: f64::NAN,
        cond_max: None,
        cond_median: None,
        rk_p2_fraction: None,
        rk_p2_max_dev: None,
        slope_jump: f64::NAN,
        patch_membrane: f64::NAN,
        patch_bending: f64::NAN,
        zero_modes: None,
        lambda4: None,
        points_per_element: f64::NAN,
        support_mean: f64::NAN,
        support_max: 0,
        ns_per_point: f64::NAN,
        error: None,
    };
    let run = |row: &mut PropertyRow| -> Result<()> {
        let mesh = unit_square(n)?;
        row.dofs = mesh.num_nodes();
        let built = Built::new(cfg, mesh)?;
        let b = built.basis();
        let (e0, e1, e2) = partition_of_unity_error(b)?;
        row.pu_error = e0;
        row.pu_grad_error = e1;
        row.pu_hess_error = e2;
        let eps = if b.evaluable_on_edges() { 1e-6 } else { 1e-3 };
        row.slope_jump = slope_jump(b, eps)?;
        let t0 = Instant::now();
        let table = built.table(&cfg.quadrature)?;
        row.ns_per_point = t0.elapsed().as_secs_f64() * 1e9 / table.num_points() as f64;
        if built.rk().is_some() {
            row.cond_max = Some(table.max_cond);
            row.cond_median = Some(table.median_cond);
            let (frac, dev) = p2_agreement(b.mesh(), &table);
            row.rk_p2_fraction = Some(frac);
            row.rk_p2_max_dev = Some(dev);
        }
        row.points_per_element = table.num_points() as f64 / table.num_elements() as f64;
        row.support_mean = table.mean_support();
        row.support_max = table.max_support();
        let (pm, pb) = patch_residuals(b, &table)?;
        row.patch_membrane = pm;
        row.patch_bending = pb;
        // Free plate on a coarser mesh (dense eigenvalues).
        let nf = n.min(4);
        let built_f = Built::new(cfg, unit_square(nf)?)?;
        let tf = built_f.table(&cfg.quadrature)?;
        let mass_rule: Rule = if built_f.basis().evaluable_on_edges() {
            "cells-deg4"
        } else {
            "sub8-deg5"
        }
        .parse()?;
        let tm = built_f.table(&mass_rule)?;
        let (z, l4) = free_plate_modes(built_f.basis(), &tf, &tm)?;
        row.zero_modes = Some(z);
        row.lambda4 = Some(l4);
        Ok(())
    };
    if let Err(e) = run(&mut row) {
        row.error = Some(e.to_string());
    }
    row
}

/// Runs one problem on one mesh.
pub fn solve_problem(cfg: &Config, problem: &'static str, n: usize) -> ProblemRow {
    let t0 = Instant::now();
    let mut row = ProblemRow {
        basis: cfg.basis,
        offset: cfg.offset,
        quadrature: cfg.quadrature.to_string(),
        problem: problem.to_string(),
        n,
        dofs: 0,
        h: 0.0,
        error: None,
        rate: None,
        value: None,
        reference: 0.0,
        seconds: 0.0,
        failure: None,
        pu_error: None,
        cond_max: None,
        slope_jump: None,
        patch_membrane: None,
        patch_bending: None,
        zero_modes: None,
        ns_per_point: None,
    };
    let run = |row: &mut ProblemRow| -> Result<()> {
        match problem {
            "ss-plate" | "clamped-plate" => {
                let mesh = unit_square(n)?;
                row.dofs = mesh.num_nodes();
                row.h = mesh.max_edge_length();
                let built = Built::new(cfg, mesh)?;
                let b = built.basis();
                let table = built.table(&cfg.quadrature)?;
                let support = if problem == "ss-plate" {
                    Support::SimplySupported
                } else {
                    Support::Clamped
                };
                let supports: Vec<(u32, Support)> = (0..4).map(|t| (t, support)).collect();
                let method = if cfg.basis == BasisKind::Dms {
                    BcMethod::Trace
                } else {
                    BcMethod::Nodal
                };
                let (c, _) = kirchhoff::solve(b, &table, 1.0, 0.3, &supports, method, &|_| 1.0).map_err(|e| match e {
                    Error::Linalg(m) if cfg.basis == BasisKind::Bezier => Error::Linalg(format!(
                        "{m} (a C⁰ basis has no bending stiffness for piecewise-linear modes)"
                    )),
                    e => e,
                })?;
                let w = evaluate(b, &c, &Vec2::new(0.5, 0.5))?.0;
                let reference = if problem == "ss-plate" {
                    navier_uniform(&Vec2::new(0.5, 0.5), 1.0, 1.0, 1.0)
                } else {
                    CLAMPED_SQUARE_CENTRE
                };
                row.reference = reference;
                row.value = Some(w);
                row.error = Some(((w - reference) / reference).abs());
            }
            "plate-hole" => {
                let (mesh, map) = plate_with_hole_structured(n, 0.5, 2.0)?;
                row.dofs = 2 * mesh.num_nodes();
                row.h = mesh.max_edge_length();
                let built = Built::new(cfg, mesh)?;
                let b = built.basis();
                let table = built.table(&cfg.quadrature)?;
                let fine_rule: Rule = if b.evaluable_on_edges() {
                    "cells-deg6"
                } else {
                    "sub8-deg6"
                }
                .parse()?;
                let fine = if b.evaluable_on_edges() && cfg.basis == BasisKind::Bezier {
                    built.table(&"sub4-deg8".parse()?)?
                } else {
                    built.table(&fine_rule)?
                };
                let r = membrane::plate_with_hole(
                    b,
                    &table,
                    &fine,
                    &map,
                    &Kirsch::paper(),
                    cfg.basis != BasisKind::Dms,
                )?;
                row.value = Some(r.l2_stress_error);
                row.error = Some(r.l2_stress_error_rel);
            }
            other => return Err(Error::Input(format!("unknown study problem '{other}'"))),
        }
        Ok(())
    };
    if let Err(e) = run(&mut row) {
        row.failure = Some(e.to_string());
    }
    row.seconds = t0.elapsed().as_secs_f64();
    row
}

/// All configurations of the property sweep.
pub fn sweep_configs(opts: &StudyOptions) -> Vec<Config> {
    let mut v = Vec::new();
    for basis in [BasisKind::Rkdms, BasisKind::Dms] {
        for &offset in &opts.offsets {
            for rule in &opts.rules {
                v.push(Config {
                    membrane: crate::shell::assumed::MembraneStrain::Exact,
                    basis,
                    offset,
                    quadrature: *rule,
                });
            }
        }
    }
    for rule in &opts.rules {
        v.push(Config {
            membrane: crate::shell::assumed::MembraneStrain::Exact,
            basis: BasisKind::Bezier,
            offset: 0.0,
            quadrature: *rule,
        });
    }
    v
}

pub const PROBLEMS: [&str; 3] = ["ss-plate", "clamped-plate", "plate-hole"];

/// Runs the study; `progress` is called with a line per finished item.
pub fn run(opts: &StudyOptions, progress: &mut dyn FnMut(&str)) -> StudyReport {
    let mut properties = Vec::new();
    for cfg in sweep_configs(opts) {
        let r = properties_row(&cfg, opts.property_n);
        progress(&format!(
            "properties {:<28} PU {:.1e} jump {:.1e} patch {:.1e}/{:.1e} zero modes {:?}{}",
            cfg.label(),
            r.pu_error,
            r.slope_jump,
            r.patch_membrane,
            r.patch_bending,
            r.zero_modes,
            r.error
                .as_deref()
                .map(|e| format!(" FAILED: {e}"))
                .unwrap_or_default()
        ));
        properties.push(r);
    }
    let mut rows = Vec::new();
    // Sensitivity over offsets and rules on one mesh, then convergence for selected configs.
    let nmid = opts.problem_ns[opts.problem_ns.len() / 2];
    let mut configs: Vec<(Config, Vec<usize>)> = sweep_configs(opts)
        .into_iter()
        .filter(|c| !opts.convergence_configs.iter().any(|d| same(c, d)))
        .map(|c| (c, vec![nmid]))
        .collect();
    configs.extend(
        opts.convergence_configs
            .iter()
            .map(|c| (c.clone(), opts.problem_ns.clone())),
    );
    for (cfg, ns) in &configs {
        for problem in PROBLEMS {
            let mut prev: Option<(f64, f64)> = None;
            for &n in ns {
                let mut r = solve_problem(cfg, problem, n);
                if let (Some(e), Some((ep, hp))) = (r.error, prev) {
                    r.rate = Some((ep / e).ln() / (hp / r.h).ln());
                }
                prev = r.error.map(|e| (e, r.h));
                progress(&format!(
                    "{:<13} {:<28} n={:<3} dofs={:<6} error={} rate={} {:.2}s{}",
                    problem,
                    cfg.label(),
                    n,
                    r.dofs,
                    r.error.map(|e| format!("{e:.3e}")).unwrap_or("-".into()),
                    r.rate.map(|e| format!("{e:.2}")).unwrap_or("-".into()),
                    r.seconds,
                    r.failure
                        .as_deref()
                        .map(|e| format!(" FAILED: {e}"))
                        .unwrap_or_default()
                ));
                rows.push(r);
            }
        }
    }
    // Order rows by basis (default last), then configuration, problem, mesh.
    let default = choose_default(&rows, &properties);
    StudyReport {
        properties,
        rows,
        default,
    }
}

fn properties_row(cfg: &Config, n: usize) -> PropertyRow {
    properties(cfg, n)
}

fn same(a: &Config, b: &Config) -> bool {
    a.basis == b.basis && (a.offset - b.offset).abs() < 1e-12 && a.quadrature == b.quadrature
}

/// Copies each configuration's property measurements into its problem rows.
pub fn attach_properties(report: &mut StudyReport) {
    let fin = |x: f64| x.is_finite().then_some(x);
    for r in report.rows.iter_mut() {
        let p = report.properties.iter().find(|p| {
            p.basis == r.basis
                && (p.offset - r.offset).abs() < 1e-12
                && p.quadrature == r.quadrature
                && p.error.is_none()
        });
        if let Some(p) = p {
            r.pu_error = fin(p.pu_error);
            r.cond_max = p.cond_max;
            r.slope_jump = fin(p.slope_jump);
            r.patch_membrane = fin(p.patch_membrane);
            r.patch_bending = fin(p.patch_bending);
            r.zero_modes = p.zero_modes;
            r.ns_per_point = fin(p.ns_per_point);
        }
    }
}

/// The default, from the evidence alone: among the configurations run over the whole mesh
/// sequence that solved every problem on the finest mesh, take those whose geometric mean of the
/// three relative errors is within 5 % of the best; among these prefer one that passes the bending
/// and membrane patch tests (residual < 1e-10, from the property rows), then the fewest quadrature
/// points per element. Wall times are reported but not used (they are noisy on a shared machine).
pub fn choose_default(rows: &[ProblemRow], properties: &[PropertyRow]) -> DefaultChoice {
    let key = |b: BasisKind, o: f64, q: &str| (b, (o * 1e6).round() as i64, q.to_string());
    let nmax = rows.iter().map(|r| r.n).max().unwrap_or(0);
    let mut cands: Vec<((BasisKind, i64, String), f64)> = Vec::new();
    let mut seen = Vec::new();
    for r in rows {
        let k = key(r.basis, r.offset, &r.quadrature);
        if seen.contains(&k) {
            continue;
        }
        seen.push(k.clone());
        let finest: Vec<&ProblemRow> = rows
            .iter()
            .filter(|s| s.n == nmax && key(s.basis, s.offset, &s.quadrature) == k)
            .collect();
        if finest.len() != PROBLEMS.len() || finest.iter().any(|r| r.error.is_none()) {
            continue;
        }
        let gm = (finest
            .iter()
            .map(|r| r.error.unwrap().max(1e-300).ln())
            .sum::<f64>()
            / finest.len() as f64)
            .exp();
        cands.push((k, gm));
    }
    let Some(best) = cands.iter().map(|c| c.1).reduce(f64::min) else {
        return DefaultChoice {
            basis: BasisKind::Dms,
            offset: 0.4,
            quadrature: Rule::default().to_string(),
            reason:
                "no configuration solved every problem on the finest mesh; library default kept"
                    .into(),
        };
    };
    let prop = |k: &(BasisKind, i64, String)| {
        properties
            .iter()
            .find(|p| key(p.basis, p.offset, &p.quadrature) == *k && p.error.is_none())
    };
    let mut near: Vec<&((BasisKind, i64, String), f64)> =
        cands.iter().filter(|c| c.1 <= 1.05 * best).collect();
    near.sort_by(|a, b| {
        let pa = prop(&a.0);
        let pb = prop(&b.0);
        let pass = |p: Option<&PropertyRow>| {
            p.is_some_and(|p| p.patch_bending < 1e-10 && p.patch_membrane < 1e-10)
        };
        let pts =
            |p: Option<&PropertyRow>| p.map(|p| p.points_per_element).unwrap_or(f64::INFINITY);
        pass(pb)
            .cmp(&pass(pa))
            .then(pts(pa).total_cmp(&pts(pb)))
            .then(a.1.total_cmp(&b.1))
    });
    let (k, gm) = near[0].clone();
    let p = prop(&k);
    DefaultChoice {
        basis: k.0,
        offset: k.1 as f64 / 1e6,
        quadrature: k.2.clone(),
        reason: format!(
            "geometric mean of the relative errors of ss-plate, clamped-plate and plate-hole on the finest mesh (n = {nmax}) \
             {gm:.3e}, within 5 % of the best ({best:.3e}) among {} configurations; of the {} within 5 %, it passes the patch \
             tests{} with the fewest quadrature points per element ({})",
            cands.len(),
            near.len(),
            p.map(|p| format!(
                " (residuals {:.1e} / {:.1e})",
                p.patch_membrane, p.patch_bending
            ))
            .unwrap_or_default(),
            p.map(|p| format!("{:.0}", p.points_per_element))
                .unwrap_or("?".into())
        ),
    }
}

/// Writes `basis.json` and `basis.md` (tables) into `dir`.
pub fn write_report(report: &StudyReport, dir: &std::path::Path) -> Result<()> {
    let io = |p: &std::path::Path, e: std::io::Error| Error::Io {
        path: p.display().to_string(),
        msg: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let jp = dir.join("basis.json");
    let json = serde_json::to_string_pretty(report).map_err(|e| Error::Io {
        path: jp.display().to_string(),
        msg: e.to_string(),
    })?;
    std::fs::write(&jp, json).map_err(|e| io(&jp, e))?;
    let mp = dir.join("basis.md");
    std::fs::write(&mp, markdown(report)).map_err(|e| io(&mp, e))?;
    Ok(())
}

fn fmt_opt(x: Option<f64>, prec: usize) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.prec$e}"),
        _ => "–".into(),
    }
}

/// Markdown tables of a report.
pub fn markdown(report: &StudyReport) -> String {
    let mut s = String::new();
    s.push_str("# Basis study (`rkdms study basis`)\n\n");
    s.push_str(&format!(
        "**Default:** {} ρ = {} with `{}` quadrature — {}\n\n",
        report.default.basis.name(),
        report.default.offset,
        report.default.quadrature,
        report.default.reason
    ));
    s.push_str("## Properties (unit square)\n\n");
    s.push_str("| basis | ρ | rule | pts/el | PU | h·ΣN' | h²·ΣN'' | cond(D) max | slope jump | patch membrane | patch bending | free-plate λ<1 | λ₄ | support | ns/pt |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in &report.properties {
        if let Some(e) = &r.error {
            s.push_str(&format!(
                "| {} | {} | {} | failed: {} |||||||||||||\n",
                r.basis.name(),
                r.offset,
                r.quadrature,
                e.replace('|', "/")
            ));
            continue;
        }
        s.push_str(&format!(
            "| {} | {} | {} | {:.0} | {:.1e} | {:.1e} | {:.1e} | {} | {:.2e} | {:.1e} | {:.1e} | {} | {} | {:.2} (max {}) | {:.0} |\n",
            r.basis.name(),
            r.offset,
            r.quadrature,
            r.points_per_element,
            r.pu_error,
            r.pu_grad_error,
            r.pu_hess_error,
            fmt_opt(r.cond_max, 1),
            r.slope_jump,
            r.patch_membrane,
            r.patch_bending,
            r.zero_modes.map(|z| z.to_string()).unwrap_or("–".into()),
            r.lambda4.map(|l| format!("{l:.4}")).unwrap_or("–".into()),
            r.support_mean,
            r.support_max,
            r.ns_per_point
        ));
    }
    for problem in PROBLEMS {
        s.push_str(&format!("\n## {problem}\n\n| basis | ρ | rule | n | dofs | relative error | rate | seconds |\n|---|---|---|---|---|---|---|---|\n"));
        for r in report.rows.iter().filter(|r| r.problem == problem) {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {:.2} |\n",
                r.basis.name(),
                r.offset,
                r.quadrature,
                r.n,
                r.dofs,
                match (&r.failure, r.error) {
                    (Some(f), _) => format!("failed: {}", f.replace('|', "/")),
                    (None, e) => fmt_opt(e, 3),
                },
                r.rate.map(|x| format!("{x:.2}")).unwrap_or("–".into()),
                r.seconds
            ));
        }
    }
    s
}

/// Charts of a report (SVG + PNG) into `dir`:
/// `<problem>-error-dofs`, `<problem>-error-time` (convergence configurations),
/// `<problem>-error-offset` (sensitivity on one mesh), `patch-bending-offset`, `slope-jump-offset`.
pub fn write_charts(
    report: &StudyReport,
    dir: &std::path::Path,
) -> Result<Vec<std::path::PathBuf>> {
    use crate::plot::{Chart, Scale, Series};
    let mut written = Vec::new();
    let key = |b: BasisKind, o: f64, q: &str| (b, (o * 1e6).round() as i64, q.to_string());
    let label = |b: BasisKind, o: f64, q: &str| match b {
        BasisKind::Bezier => format!("bezier {q}"),
        _ => format!("{} ρ={:.0}% {q}", b.name(), 100.0 * o),
    };
    // Configurations with more than one mesh are the convergence configurations.
    let mut conv: Vec<(BasisKind, i64, String)> = Vec::new();
    for r in &report.rows {
        let k = key(r.basis, r.offset, &r.quadrature);
        let count = report
            .rows
            .iter()
            .filter(|s| key(s.basis, s.offset, &s.quadrature) == k && s.problem == r.problem)
            .count();
        if count > 1 && !conv.contains(&k) {
            conv.push(k);
        }
    }
    for problem in PROBLEMS {
        for (xname, stem, xs) in [
            ("degrees of freedom", "dofs", 0),
            ("wall time of table build + solve [s]", "time", 1),
        ] {
            let mut chart = Chart::new(
                format!(
                    "{problem}: relative error against {}",
                    if xs == 0 { "DOFs" } else { "wall time" }
                ),
                xname,
                "relative error",
                Scale::Log10,
                Scale::Log10,
            );
            for k in &conv {
                let pts: Vec<(f64, f64)> = report
                    .rows
                    .iter()
                    .filter(|r| r.problem == problem && key(r.basis, r.offset, &r.quadrature) == *k)
                    .filter_map(|r| {
                        r.error
                            .map(|e| (if xs == 0 { r.dofs as f64 } else { r.seconds }, e))
                    })
                    .collect();
                if !pts.is_empty() {
                    let mut s = Series::new(label(k.0, k.1 as f64 / 1e6, &k.2), pts);
                    s.dashed = k.0 != BasisKind::Dms;
                    chart.series.push(s);
                }
            }
            if xs == 0 {
                chart.reference_slopes.push((-1.0, "O(h²)".into()));
            }
            let p = dir.join(format!("{problem}-error-{stem}"));
            if chart.series.iter().any(|s| !s.points.is_empty()) {
                chart.write(&p)?;
                written.push(p);
            }
        }
        // Offset sensitivity on the middle mesh.
        let nmid = report
            .rows
            .iter()
            .filter(|r| r.problem == problem)
            .map(|r| r.n)
            .fold(0, usize::max)
            / 2;
        let mut chart = Chart::new(
            format!("{problem}: relative error against knot offset (n = {nmid})"),
            "knot offset ρ",
            "relative error",
            Scale::Log10,
            Scale::Log10,
        );
        let mut groups: Vec<(BasisKind, String)> = Vec::new();
        for r in report
            .rows
            .iter()
            .filter(|r| r.problem == problem && r.n == nmid && r.basis != BasisKind::Bezier)
        {
            if !groups.contains(&(r.basis, r.quadrature.clone())) {
                groups.push((r.basis, r.quadrature.clone()));
            }
        }
        for (b, q) in &groups {
            let mut pts: Vec<(f64, f64)> = report
                .rows
                .iter()
                .filter(|r| {
                    r.problem == problem && r.n == nmid && r.basis == *b && r.quadrature == *q
                })
                .filter_map(|r| r.error.map(|e| (r.offset, e)))
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            pts.dedup_by(|a, b| a.0 == b.0);
            let mut s = Series::new(format!("{} {q}", b.name()), pts);
            s.dashed = *b == BasisKind::Rkdms;
            chart.series.push(s);
        }
        let p = dir.join(format!("{problem}-error-offset"));
        if chart.series.iter().any(|s| !s.points.is_empty()) {
            chart.write(&p)?;
            written.push(p);
        }
    }
    for (stem, title, f) in [
        (
            "patch-bending-offset",
            "bending patch-test residual against knot offset",
            0,
        ),
        (
            "slope-jump-offset",
            "h·|slope jump| across mesh edges against knot offset",
            1,
        ),
    ] {
        let mut chart = Chart::new(
            title,
            "knot offset ρ",
            if f == 0 { "residual" } else { "h·|[∇u]|" },
            Scale::Log10,
            Scale::Log10,
        );
        let mut groups: Vec<(BasisKind, String)> = Vec::new();
        for r in report
            .properties
            .iter()
            .filter(|r| r.basis != BasisKind::Bezier)
        {
            let g = (
                r.basis,
                if f == 0 {
                    r.quadrature.clone()
                } else {
                    String::new()
                },
            );
            if !groups.contains(&g) {
                groups.push(g);
            }
        }
        for (b, q) in &groups {
            let mut pts: Vec<(f64, f64)> = report
                .properties
                .iter()
                .filter(|r| r.basis == *b && (f == 1 || r.quadrature == *q) && r.error.is_none())
                .map(|r| {
                    (
                        r.offset,
                        if f == 0 {
                            r.patch_bending.max(1e-17)
                        } else {
                            r.slope_jump
                        },
                    )
                })
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            pts.dedup_by(|a, b| a.0 == b.0);
            let mut s = Series::new(format!("{} {q}", b.name()).trim().to_string(), pts);
            s.dashed = *b == BasisKind::Rkdms;
            chart.series.push(s);
        }
        let p = dir.join(stem);
        chart.write(&p)?;
        written.push(p);
    }
    Ok(written)
}
