//! RKDMS equals the P2 Lagrange basis wherever only the six nodes of the element are active
//! (dms.md §3.3): the reproducing conditions then fix Φ uniquely.
use rkdms::mesh::generate::{Diagonal, rectangle};
use rkdms::study::basis::{BasisKind, Built, Config, p2_agreement};

#[test]
fn rkdms_is_p2_lagrange_in_most_of_each_triangle() {
    let mesh = rectangle(8, 8, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash).unwrap();
    let mut fractions = Vec::new();
    for offset in [0.02, 0.08, 0.25] {
        let cfg = Config {
            membrane: rkdms::shell::assumed::MembraneStrain::Exact,
            basis: BasisKind::Rkdms,
            offset,
            quadrature: "sub8-deg5".parse().unwrap(),
        };
        let built = Built::new(&cfg, mesh.clone()).unwrap();
        let table = built.table(&cfg.quadrature).unwrap();
        let (frac, dev) = p2_agreement(&mesh, &table);
        assert!(dev > 1e-6, "elsewhere RKDMS differs from P2");
        fractions.push(frac);
    }
    // The P2 region shrinks as the knot offset grows (notes: 97 % / 89 % / 71 % of the area).
    assert!(
        fractions[0] > 0.9
            && fractions[0] > fractions[1]
            && fractions[1] > fractions[2]
            && fractions[2] > 0.5,
        "{fractions:?}"
    );
    eprintln!("P2 fractions at 2 / 8 / 25 %: {fractions:?}");
}
