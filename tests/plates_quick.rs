use rkdms::basis::bezier::Bezier;
use rkdms::basis::dms::Dms;
use rkdms::basis::knots::KnotParams;
use rkdms::basis::rk::Rk;
use rkdms::basis::table::BasisTable;
use rkdms::basis::{Basis, evaluate};
use rkdms::geom::Vec2;
use rkdms::mesh::generate::{Diagonal, rectangle, plate_with_hole_structured};
use rkdms::plate::kirchhoff::{BcMethod, Support, solve};
use rkdms::plate::exact::*;
use rkdms::plate::membrane::plate_with_hole;
use rkdms::quadrature::Rule;

#[test]
fn quick() {
    for (bname, rule) in [("dms", "cells-deg2"), ("rkdms", "paper"), ("rkdms", "sub6-deg5")] {
        for off in [0.08, 0.4] {
            if bname == "bezier" && off > 0.1 { continue; }
            for n in [4, 8, 16, 32] {
                let mesh = rectangle(n, n, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash).unwrap();
                let kp = KnotParams { offset: off, ..Default::default() };
                let rule: Rule = rule.parse().unwrap();
                let t0 = std::time::Instant::now();
                let (basis, rk): (Box<dyn Basis>, bool) = match bname {
                    "dms" => (Box::new(Dms::new(mesh.clone(), &kp).unwrap()), false),
                    "rkdms" => (Box::new(Rk::new(Dms::new(mesh.clone(), &kp).unwrap())), true),
                    _ => (Box::new(Bezier::new(mesh.clone())), false),
                };
                let table = BasisTable::build(basis.as_ref(), None, &rule).unwrap();
                let tb = t0.elapsed();
                let all: Vec<(u32, Support)> = (0..4).map(|t| (t, Support::Clamped)).collect();
                let ss: Vec<(u32, Support)> = (0..4).map(|t| (t, Support::SimplySupported)).collect();
                let method = if rk { BcMethod::Nodal } else { BcMethod::Trace };
                let (c, st) = solve(basis.as_ref(), &table, 1.0, 0.3, &all, method, &|_| 1.0).unwrap();
                let wc = evaluate(basis.as_ref(), &c, &Vec2::new(0.5, 0.5)).unwrap().0;
                let (c2, _) = solve(basis.as_ref(), &table, 1.0, 0.3, &ss, method, &|_| 1.0).unwrap();
                let ws = evaluate(basis.as_ref(), &c2, &Vec2::new(0.5, 0.5)).unwrap().0;
                println!("{bname} {rule} off {off} n {n}: clamped {:.5} ss {:.5} qp/el {} rows {} rank {} viol {:.1e} t {:?}", wc / CLAMPED_SQUARE_CENTRE, ws / 0.00406235, table.num_points()/table.num_elements(), st.constraint_rows, st.constraint_rank, st.max_constraint_violation, tb);
            }
        }
    }
}
