//! Rigid-body reference for the stiff limit of the shell double pendulum (benchmarks §5).
//!
//! Body 1 turns about a fixed pivot A (spherical joint to ground). Body 2, if present, is joined
//! to body 1 at two points B and C (two spherical joints), which for rigid bodies is a hinge about
//! the line BC: 3 + 1 DOFs. Minimal coordinates: the unit quaternion p of body 1 and the hinge
//! angle θ; velocities u = (ω₁ in world axes, θ'). A material point of body 2 at initial position
//! Y sits at `A + R₁ (B₀ − A) + R₁ H(θ) (Y − B₀)`, H = rotation about the body-1-fixed axis BC.
//!
//! Equations of motion by projecting Newton–Euler (Kane): with the body velocity Jacobians
//! `v_c = J_v u`, `ω = J_ω u`,
//!
//! ```text
//! Σ_b [J_vᵀ m J_v + J_ωᵀ I_c J_ω] u' = Σ_b [J_vᵀ m (g − a⁰) − J_ωᵀ (I_c α⁰ + ω × I_c ω)]
//! ```
//!
//! where a⁰, α⁰ are the centroid and angular accelerations at u' = 0. Classical RK4 on
//! (p, θ, ω₁, θ'); R₁ is taken from p/|p|, so the norm of p does not enter the dynamics.
//! Energy `T + V` (V = −Σ m g·c) and the vertical angular momentum about A are invariants.
//! Units SI; gravity is a vector (m/s²), (0, 0, −g) in the scenes.

use nalgebra::{Matrix3, Matrix4, SMatrix, SVector, Vector3, Vector4};

/// Mass, centroid and central inertia tensor (world axes) of a rigid body in its initial pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBody {
    pub mass: f64,
    pub centroid: Vector3<f64>,
    /// About the centroid (tensor convention `∫ (|r|² 1 − r rᵀ) dm`).
    pub inertia: Matrix3<f64>,
}

impl RigidBody {
    /// An octant of a sphere of radius `radius` (areal density ρh) from its closed forms in its
    /// own axes (sphere centre at the origin, corners (R,0,0), (0,R,0), (0,0,R)): m = ρh πR²/2,
    /// centroid (R/2)(1,1,1), I_O = (2/3) m R² on the diagonal and −2 m R²/(3π) off it. Placed by
    /// `x ↦ rot x + trans`.
    pub fn octant(radius: f64, areal_density: f64, rot: Matrix3<f64>, trans: Vector3<f64>) -> Self {
        let r = radius;
        let m = areal_density * std::f64::consts::PI * r * r / 2.0;
        let c = Vector3::repeat(r / 2.0);
        let off = -m * 2.0 * r * r / (3.0 * std::f64::consts::PI);
        let mut io = Matrix3::repeat(off);
        for i in 0..3 {
            io[(i, i)] = 2.0 / 3.0 * m * r * r;
        }
        let ic = io - m * (Matrix3::identity() * c.norm_squared() - c * c.transpose());
        RigidBody {
            mass: m,
            centroid: rot * c + trans,
            inertia: rot * ic * rot.transpose(),
        }
    }
}

/// The rotation taking triangle `p` onto the congruent triangle `q` (frames built from the
/// first edge and the normal).
pub fn rotation_between(p: [Vector3<f64>; 3], q: [Vector3<f64>; 3]) -> Matrix3<f64> {
    let frame = |t: [Vector3<f64>; 3]| {
        let e1 = (t[1] - t[0]).normalize();
        let e3 = (t[1] - t[0]).cross(&(t[2] - t[0])).normalize();
        Matrix3::from_columns(&[e1, e3.cross(&e1), e3])
    };
    frame(q) * frame(p).transpose()
}

/// Body 2 and its hinge to body 1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hinge {
    pub body: RigidBody,
    /// Initial positions of the two joint points (B₀ is the hinge point, BC the axis).
    pub b: Vector3<f64>,
    pub c: Vector3<f64>,
}

/// One or two rigid bodies hanging from a spherical joint at `pivot`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidPendulum {
    pub pivot: Vector3<f64>,
    pub body1: RigidBody,
    pub hinge: Option<Hinge>,
    pub gravity: Vector3<f64>,
}

/// State: quaternion (w, x, y, z) of body 1, hinge angle θ (rad), ω₁ (rad/s, world), θ'.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidState {
    pub t: f64,
    pub quat: Vector4<f64>,
    pub theta: f64,
    pub omega: Vector3<f64>,
    pub theta_dot: f64,
}

impl RigidState {
    /// At rest in the initial pose at time `t`.
    pub fn rest(t: f64) -> Self {
        RigidState {
            t,
            quat: Vector4::new(1.0, 0.0, 0.0, 0.0),
            theta: 0.0,
            omega: Vector3::zeros(),
            theta_dot: 0.0,
        }
    }
    fn to_vec(self) -> SVector<f64, 9> {
        let mut y = SVector::<f64, 9>::zeros();
        y.fixed_rows_mut::<4>(0).copy_from(&self.quat);
        y[4] = self.theta;
        y.fixed_rows_mut::<3>(5).copy_from(&self.omega);
        y[8] = self.theta_dot;
        y
    }
    fn from_vec(t: f64, y: &SVector<f64, 9>) -> Self {
        RigidState {
            t,
            quat: y.fixed_rows::<4>(0).into(),
            theta: y[4],
            omega: y.fixed_rows::<3>(5).into(),
            theta_dot: y[8],
        }
    }
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)
}

fn quat_rotation(p: &Vector4<f64>) -> Matrix3<f64> {
    let q = p / p.norm();
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// Rodrigues rotation by `angle` about the unit vector `u`.
fn axis_rotation(u: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let k = skew(u);
    Matrix3::identity() + angle.sin() * k + (1.0 - angle.cos()) * k * k
}

/// Kinematics of one configuration and velocity.
struct Kin {
    r1: Matrix3<f64>,
    /// Centroid of body 1 relative to A.
    rho1: Vector3<f64>,
    /// Body 2: R₂, hinge point relative to A, world axis n, centroid relative to the hinge point.
    r2: Matrix3<f64>,
    rho_b: Vector3<f64>,
    n: Vector3<f64>,
    r: Vector3<f64>,
}

impl RigidPendulum {
    fn axis0(h: &Hinge) -> Vector3<f64> {
        (h.c - h.b).normalize()
    }

    fn kin(&self, s: &RigidState) -> Kin {
        let r1 = quat_rotation(&s.quat);
        let rho1 = r1 * (self.body1.centroid - self.pivot);
        match &self.hinge {
            Some(h) => {
                let u0 = Self::axis0(h);
                let r2 = r1 * axis_rotation(&u0, s.theta);
                Kin {
                    r1,
                    rho1,
                    r2,
                    rho_b: r1 * (h.b - self.pivot),
                    n: r1 * u0,
                    r: r2 * (h.body.centroid - h.b),
                }
            }
            None => Kin {
                r1,
                rho1,
                r2: Matrix3::identity(),
                rho_b: Vector3::zeros(),
                n: Vector3::zeros(),
                r: Vector3::zeros(),
            },
        }
    }

    /// Velocity Jacobians (3 × 4; the 4th column is θ') of each body: (J_v, J_ω).
    fn jacobians(&self, k: &Kin) -> [(SMatrix<f64, 3, 4>, SMatrix<f64, 3, 4>); 2] {
        let mut jv1 = SMatrix::<f64, 3, 4>::zeros();
        let mut jw1 = SMatrix::<f64, 3, 4>::zeros();
        jv1.fixed_columns_mut::<3>(0).copy_from(&(-skew(&k.rho1)));
        jw1.fixed_columns_mut::<3>(0)
            .copy_from(&Matrix3::identity());
        let mut jv2 = SMatrix::<f64, 3, 4>::zeros();
        let mut jw2 = SMatrix::<f64, 3, 4>::zeros();
        if self.hinge.is_some() {
            jv2.fixed_columns_mut::<3>(0)
                .copy_from(&(-skew(&(k.rho_b + k.r))));
            jv2.set_column(3, &k.n.cross(&k.r));
            jw2.fixed_columns_mut::<3>(0)
                .copy_from(&Matrix3::identity());
            jw2.set_column(3, &k.n);
        }
        [(jv1, jw1), (jv2, jw2)]
    }

    fn velocities(s: &RigidState) -> Vector4<f64> {
        Vector4::new(s.omega[0], s.omega[1], s.omega[2], s.theta_dot)
    }

    /// World central inertia tensors of the two bodies.
    fn inertias(&self, k: &Kin) -> [Matrix3<f64>; 2] {
        let i1 = k.r1 * self.body1.inertia * k.r1.transpose();
        let i2 = match &self.hinge {
            Some(h) => k.r2 * h.body.inertia * k.r2.transpose(),
            None => Matrix3::zeros(),
        };
        [i1, i2]
    }

    /// Generalized mass matrix (4 × 4; for one body the θ' row and column are unit and zero).
    fn mass_matrix(&self, k: &Kin) -> Matrix4<f64> {
        let js = self.jacobians(k);
        let is = self.inertias(k);
        let ms = [self.body1.mass, self.hinge.map_or(0.0, |h| h.body.mass)];
        let mut m = Matrix4::zeros();
        for b in 0..2 {
            let (jv, jw) = &js[b];
            m += ms[b] * jv.transpose() * jv + jw.transpose() * is[b] * jw;
        }
        if self.hinge.is_none() {
            m[(3, 3)] = 1.0;
        }
        m
    }

    /// (ω₁', θ'') at state `s`.
    pub fn accelerations(&self, s: &RigidState) -> (Vector3<f64>, f64) {
        let k = self.kin(s);
        let js = self.jacobians(&k);
        let is = self.inertias(&k);
        let w1 = s.omega;
        let w2 = w1 + s.theta_dot * k.n;
        // Accelerations at u' = 0 (velocity-product terms).
        let a1 = w1.cross(&w1.cross(&k.rho1));
        let al2 = s.theta_dot * w1.cross(&k.n);
        let a2 = w1.cross(&w1.cross(&k.rho_b)) + al2.cross(&k.r) + w2.cross(&w2.cross(&k.r));
        let mut q = Vector4::zeros();
        let (jv, jw) = &js[0];
        q += jv.transpose() * (self.body1.mass * (self.gravity - a1))
            - jw.transpose() * w1.cross(&(is[0] * w1));
        if let Some(h) = &self.hinge {
            let (jv, jw) = &js[1];
            q += jv.transpose() * (h.body.mass * (self.gravity - a2))
                - jw.transpose() * (is[1] * al2 + w2.cross(&(is[1] * w2)));
        }
        let m = self.mass_matrix(&k);
        let ud = m
            .cholesky()
            .expect("rigid pendulum: mass matrix is positive definite")
            .solve(&q);
        (Vector3::new(ud[0], ud[1], ud[2]), ud[3])
    }

    fn rhs(&self, t: f64, y: &SVector<f64, 9>) -> SVector<f64, 9> {
        let s = RigidState::from_vec(t, y);
        let (wd, thdd) = self.accelerations(&s);
        let p = s.quat;
        let w = s.omega;
        // p' = ½ (0, ω) ⊗ p (world angular velocity).
        let pd = 0.5
            * Vector4::new(
                -w.dot(&Vector3::new(p[1], p[2], p[3])),
                p[0] * w[0] + w[1] * p[3] - w[2] * p[2],
                p[0] * w[1] + w[2] * p[1] - w[0] * p[3],
                p[0] * w[2] + w[0] * p[2] - w[1] * p[1],
            );
        let mut d = SVector::<f64, 9>::zeros();
        d.fixed_rows_mut::<4>(0).copy_from(&pd);
        d[4] = s.theta_dot;
        d.fixed_rows_mut::<3>(5).copy_from(&wd);
        d[8] = if self.hinge.is_some() { thdd } else { 0.0 };
        d
    }

    /// One classical RK4 step of size `h`.
    pub fn step(&self, s: &RigidState, h: f64) -> RigidState {
        let y = s.to_vec();
        let t = s.t;
        let k1 = self.rhs(t, &y);
        let k2 = self.rhs(t + h / 2.0, &(y + h / 2.0 * k1));
        let k3 = self.rhs(t + h / 2.0, &(y + h / 2.0 * k2));
        let k4 = self.rhs(t + h, &(y + h * k3));
        let y1 = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        let mut s1 = RigidState::from_vec(t + h, &y1);
        // Renormalising keeps |p| near 1; R₁ uses p/|p| anyway.
        s1.quat /= s1.quat.norm();
        s1
    }

    /// Integrates to `t_end` with steps of at most `h_max` (equal steps, exact end time).
    pub fn advance(&self, s: &RigidState, t_end: f64, h_max: f64) -> RigidState {
        let span = t_end - s.t;
        if span <= 0.0 {
            return *s;
        }
        let k = (span / h_max * (1.0 - 1e-12)).ceil().max(1.0) as usize;
        let h = span / k as f64;
        let mut cur = *s;
        for _ in 0..k {
            cur = self.step(&cur, h);
        }
        cur.t = t_end;
        cur
    }

    /// Current position of a material point with initial position `x0` on body 1 or 2.
    pub fn point_position(&self, s: &RigidState, body: usize, x0: Vector3<f64>) -> Vector3<f64> {
        let k = self.kin(s);
        match (body, &self.hinge) {
            (1, _) => self.pivot + k.r1 * (x0 - self.pivot),
            (2, Some(h)) => self.pivot + k.rho_b + k.r2 * (x0 - h.b),
            _ => panic!("rigid pendulum: no body {body}"),
        }
    }

    /// Velocity of that material point (m/s).
    pub fn point_velocity(&self, s: &RigidState, body: usize, x0: Vector3<f64>) -> Vector3<f64> {
        let k = self.kin(s);
        let x = self.point_position(s, body, x0) - self.pivot;
        match (body, &self.hinge) {
            (1, _) => s.omega.cross(&x),
            (2, Some(_)) => {
                let w2 = s.omega + s.theta_dot * k.n;
                s.omega.cross(&k.rho_b) + w2.cross(&(x - k.rho_b))
            }
            _ => panic!("rigid pendulum: no body {body}"),
        }
    }

    /// Force of the pivot on the pendulum at A (N): Σ_b m_b (a_b − g), with the centroid
    /// accelerations a_b = J_v u' + a⁰_b of the equations of motion.
    pub fn pivot_reaction(&self, s: &RigidState) -> Vector3<f64> {
        let k = self.kin(s);
        let js = self.jacobians(&k);
        let (wd, thdd) = self.accelerations(s);
        let ud = Vector4::new(wd[0], wd[1], wd[2], thdd);
        let w1 = s.omega;
        let a1 = js[0].0 * ud + w1.cross(&w1.cross(&k.rho1));
        let mut r = self.body1.mass * (a1 - self.gravity);
        if let Some(h) = &self.hinge {
            let w2 = w1 + s.theta_dot * k.n;
            let al2 = s.theta_dot * w1.cross(&k.n);
            let a2 = js[1].0 * ud
                + w1.cross(&w1.cross(&k.rho_b))
                + al2.cross(&k.r)
                + w2.cross(&w2.cross(&k.r));
            r += h.body.mass * (a2 - self.gravity);
        }
        r
    }

    /// Kinetic energy ½ uᵀ M u (J).
    pub fn kinetic(&self, s: &RigidState) -> f64 {
        let u = Self::velocities(s);
        let mut m = self.mass_matrix(&self.kin(s));
        if self.hinge.is_none() {
            m[(3, 3)] = 0.0;
        }
        0.5 * u.dot(&(m * u))
    }

    /// Gravitational potential −Σ m g·c (J).
    pub fn potential(&self, s: &RigidState) -> f64 {
        let k = self.kin(s);
        let mut v = -self.body1.mass * self.gravity.dot(&(self.pivot + k.rho1));
        if let Some(h) = &self.hinge {
            v -= h.body.mass * self.gravity.dot(&(self.pivot + k.rho_b + k.r));
        }
        v
    }

    pub fn energy(&self, s: &RigidState) -> f64 {
        self.kinetic(s) + self.potential(s)
    }

    /// Angular momentum about the pivot (kg m²/s); its component along gravity is conserved.
    pub fn angular_momentum(&self, s: &RigidState) -> Vector3<f64> {
        let k = self.kin(s);
        let is = self.inertias(&k);
        let js = self.jacobians(&k);
        let u = Self::velocities(s);
        let ms = [self.body1.mass, self.hinge.map_or(0.0, |h| h.body.mass)];
        let rc = [k.rho1, k.rho_b + k.r];
        let mut l = Vector3::zeros();
        for b in 0..if self.hinge.is_some() { 2 } else { 1 } {
            let (jv, jw) = &js[b];
            l += ms[b] * rc[b].cross(&(jv * u)) + is[b] * (jw * u);
        }
        l
    }

    /// The double pendulum of benchmarks §5 as the scene `double_pendulum.json` places it:
    /// corner plane z = 0, side s = R√2, A = 0, B = s(√3/2, ½, 0), C = s(√3/2, −½, 0),
    /// D = s(√3, 0, 0); the lower octant's pole at A and its corners (R,0,0), (0,R,0) at B, C; the
    /// upper octant's pole at D, the same corners at B, C. Returns the model and D₀.
    pub fn octant_double_pendulum(
        radius: f64,
        areal_density: f64,
        g: f64,
    ) -> (RigidPendulum, Vector3<f64>) {
        let s = radius * 2f64.sqrt();
        let h3 = 3f64.sqrt() / 2.0;
        let a = Vector3::zeros();
        let b = s * Vector3::new(h3, 0.5, 0.0);
        let c = s * Vector3::new(h3, -0.5, 0.0);
        let d = s * Vector3::new(2.0 * h3, 0.0, 0.0);
        let own = [
            Vector3::new(0.0, 0.0, radius),
            Vector3::new(radius, 0.0, 0.0),
            Vector3::new(0.0, radius, 0.0),
        ];
        let place = |to: [Vector3<f64>; 3]| {
            let rot = rotation_between(own, to);
            RigidBody::octant(radius, areal_density, rot, to[0] - rot * own[0])
        };
        let pend = RigidPendulum {
            pivot: a,
            body1: place([a, b, c]),
            hinge: Some(Hinge {
                body: place([d, b, c]),
                b,
                c,
            }),
            gravity: Vector3::new(0.0, 0.0, -g),
        };
        (pend, d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placed_octant_keeps_the_closed_form_invariants() {
        let (p, d) = RigidPendulum::octant_double_pendulum(0.5, 78.1, 9.81);
        let h = p.hinge.unwrap();
        // Congruent placement: the corner plane is z = 0 and the centroids lie R(√3/2 − 1/√3)
        // below (lower, concave up) and above (upper) it.
        let off = 0.5 * (3f64.sqrt() / 2.0 - 1.0 / 3f64.sqrt());
        assert!(
            (p.body1.centroid[2] + off).abs() < 1e-14,
            "{}",
            p.body1.centroid
        );
        assert!(
            (h.body.centroid[2] - off).abs() < 1e-14,
            "{}",
            h.body.centroid
        );
        // Central principal moments 1.8575 and 0.98813 (double) kg m² (benchmarks §5).
        let mut ev: Vec<f64> = p
            .body1
            .inertia
            .symmetric_eigenvalues()
            .iter()
            .copied()
            .collect();
        ev.sort_by(f64::total_cmp);
        assert!(
            (ev[2] - 1.8575).abs() < 1e-4 && (ev[0] - 0.98813).abs() < 1e-5,
            "{ev:?}"
        );
        assert!((d - Vector3::new(0.5 * 6f64.sqrt(), 0.0, 0.0)).norm() < 1e-14);
    }

    #[test]
    fn pivot_reaction_is_the_rate_of_momentum_minus_gravity() {
        let (p, _) = RigidPendulum::octant_double_pendulum(0.5, 7810.0 * 0.01, 9.81);
        let h = p.hinge.unwrap();
        let s = p.advance(&RigidState::rest(0.0), 0.2, 1e-4);
        let dt = 1e-4;
        let centroids = |s: &RigidState| {
            (
                p.point_position(s, 1, p.body1.centroid),
                p.point_position(s, 2, h.body.centroid),
            )
        };
        // Second differences of the centroids about t = 0.2 s: forward dt from s, and backward
        // dt by running the time-reversed state (reversed velocities) forward.
        let fwd = p.advance(&s, 0.2 + dt, 1e-5);
        let mut rev = s;
        rev.omega = -rev.omega;
        rev.theta_dot = -rev.theta_dot;
        let bwd = {
            let mut b = p.advance(&rev, 0.2 + dt, 1e-5);
            b.omega = -b.omega;
            b.theta_dot = -b.theta_dot;
            b
        };
        let (x1, y1) = centroids(&fwd);
        let (x0, y0) = centroids(&s);
        let (xm, ym) = centroids(&bwd);
        let acc =
            |p1: Vector3<f64>, p0: Vector3<f64>, pm: Vector3<f64>| (p1 - 2.0 * p0 + pm) / (dt * dt);
        let fd = p.body1.mass * (acc(x1, x0, xm) - p.gravity)
            + h.body.mass * (acc(y1, y0, ym) - p.gravity);
        let r = p.pivot_reaction(&s);
        assert!((r - fd).norm() < 1e-5 * r.norm(), "{r} vs {fd}");
    }
}
