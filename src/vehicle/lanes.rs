//! Several vehicles' RK4 steps at once (issue #16): [`Quadrotor::step`] for up to
//! [`LANES`] states of one model, one vehicle per lane of an AVX register.
//!
//! A trial flies three vehicles of one model; stepped one at a time, each step is a chain
//! of scalar operations (32 of them divisions) that leaves most of the vector unit idle.
//! Here every quantity of Eq. (3)–(5) is a register holding it for four vehicles, and each
//! lane performs exactly the operations of [`Quadrotor::step`] in the same order: the
//! quaternion product, the rotation, the normalisation and the mixer's matrix–vector
//! product as nalgebra evaluates them, each operation rounded once (no fused
//! multiply-add). So every result is bitwise the one-at-a-time result (`vehicle::tests`
//! check it for random states, with and without motor lag and drag), and the tables of
//! `eval` do not change.
//!
//! The vector code is written with `std::arch` intrinsics inside `#[target_feature]`
//! functions (safe there); the compiler's own vectorisation of the same arithmetic on
//! arrays mixed 128- and 256-bit operations with shuffles and was no faster than the
//! scalar step. On a CPU without AVX, or off x86-64, [`step_lanes`] steps the lanes one
//! at a time with [`Quadrotor::step`].

use super::{Quadrotor, RigidBodyState};

/// Vehicles per call.
pub const LANES: usize = 4;

/// A model's constants, laid out for the lanes; build once per model.
#[derive(Debug, Clone)]
pub struct LaneModel {
    model: Quadrotor,
    /// Mixer matrix, row-major: row 0 thrust, rows 1–3 torque (Eq. 5).
    m: [[f64; 4]; 4],
    drag: Option<[f64; 3]>,
    mass: f64,
    g: f64,
    inertia: [f64; 3],
    inv_inertia: [f64; 3],
    tm: f64,
}

impl LaneModel {
    /// The constants of `model`.
    pub fn new(model: &Quadrotor) -> Self {
        let mm = model.mixer().matrix();
        let p = model.params();
        let d = p.aero.linear_drag_n_per_mps;
        let j = model.inertia();
        Self {
            model: model.clone(),
            m: std::array::from_fn(|r| std::array::from_fn(|c| mm[(r, c)])),
            drag: d.iter().any(|k| *k != 0.0).then_some(d),
            mass: p.body.mass_kg,
            g: p.body.gravity_mps2,
            inertia: [j.x, j.y, j.z],
            inv_inertia: {
                let k = model.inv_inertia();
                [k.x, k.y, k.z]
            },
            tm: p.motor.time_constant_s,
        }
    }
}

/// [`Quadrotor::step`] of `states[l]` with `rpm_ss[l]` for every lane `l`, bitwise the same
/// results (the states are read where they are: no copy in). `portable` forces the
/// one-at-a-time path (tests and benchmarks compare the two).
#[allow(unsafe_code)]
pub fn step_lanes(
    m: &LaneModel,
    states: [&RigidBodyState; LANES],
    rpm_ss: [&[f64; 4]; LANES],
    dt: f64,
    portable: bool,
) -> [RigidBodyState; LANES] {
    #[cfg(target_arch = "x86_64")]
    if !portable && crate::cpu::has_avx() {
        // SAFETY: the CPU supports AVX (checked at run time just above); the function is
        // otherwise ordinary safe code.
        return unsafe { avx::step(m, states, rpm_ss, dt) };
    }
    let _ = portable;
    std::array::from_fn(|l| m.model.step(states[l], rpm_ss[l], dt))
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{LANES, LaneModel, RigidBodyState};
    use crate::math::Vec3;
    use nalgebra::{Quaternion, UnitQuaternion};
    use std::arch::x86_64::*;

    /// One f64 per lane.
    #[derive(Clone, Copy)]
    struct X(__m256d);

    /// A lane-wise operation of two `X`, one instruction, rounded once per lane.
    macro_rules! binary {
        ($name:ident, $op:ident) => {
            #[target_feature(enable = "avx")]
            #[inline]
            fn $name(self, o: X) -> X {
                X($op(self.0, o.0))
            }
        };
    }

    impl X {
        #[target_feature(enable = "avx")]
        #[inline]
        fn splat(v: f64) -> X {
            X(_mm256_set1_pd(v))
        }
        #[target_feature(enable = "avx")]
        #[inline]
        fn gather(v: [f64; LANES]) -> X {
            X(_mm256_set_pd(v[3], v[2], v[1], v[0]))
        }
        #[target_feature(enable = "avx")]
        #[inline]
        fn lanes(self) -> [f64; LANES] {
            let lo = _mm256_castpd256_pd128(self.0);
            let hi = _mm256_extractf128_pd::<1>(self.0);
            [
                _mm_cvtsd_f64(lo),
                _mm_cvtsd_f64(_mm_unpackhi_pd(lo, lo)),
                _mm_cvtsd_f64(hi),
                _mm_cvtsd_f64(_mm_unpackhi_pd(hi, hi)),
            ]
        }
        binary!(add, _mm256_add_pd);
        binary!(sub, _mm256_sub_pd);
        binary!(mul, _mm256_mul_pd);
        binary!(div, _mm256_div_pd);
        #[target_feature(enable = "avx")]
        #[inline]
        fn muls(self, k: f64) -> X {
            self.mul(X::splat(k))
        }
        /// `-x` (the sign bit flipped, as the scalar negation does).
        #[target_feature(enable = "avx")]
        #[inline]
        fn neg(self) -> X {
            X(_mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)))
        }
        #[target_feature(enable = "avx")]
        #[inline]
        fn sqrt(self) -> X {
            X(_mm256_sqrt_pd(self.0))
        }
    }

    /// A 3-vector per lane.
    #[derive(Clone, Copy)]
    struct V3 {
        x: X,
        y: X,
        z: X,
    }

    impl V3 {
        #[target_feature(enable = "avx")]
        #[inline]
        fn add(self, o: V3) -> V3 {
            V3 { x: self.x.add(o.x), y: self.y.add(o.y), z: self.z.add(o.z) }
        }
        #[target_feature(enable = "avx")]
        #[inline]
        fn scale(self, k: f64) -> V3 {
            V3 { x: self.x.muls(k), y: self.y.muls(k), z: self.z.muls(k) }
        }
        /// `self + d h`, an RK4 stage's input.
        #[target_feature(enable = "avx")]
        #[inline]
        fn axpy(self, d: V3, h: f64) -> V3 {
            self.add(d.scale(h))
        }
        /// nalgebra's `cross`: (a_y b_z − a_z b_y, a_z b_x − a_x b_z, a_x b_y − a_y b_x).
        #[target_feature(enable = "avx")]
        #[inline]
        fn cross(self, b: V3) -> V3 {
            V3 {
                x: self.y.mul(b.z).sub(self.z.mul(b.y)),
                y: self.z.mul(b.x).sub(self.x.mul(b.z)),
                z: self.x.mul(b.y).sub(self.y.mul(b.x)),
            }
        }
    }

    /// A quaternion per lane (nalgebra's coordinates: i, j, k, w).
    #[derive(Clone, Copy)]
    struct Q {
        i: X,
        j: X,
        k: X,
        w: X,
    }

    impl Q {
        #[target_feature(enable = "avx")]
        #[inline]
        fn add(self, o: Q) -> Q {
            Q { i: self.i.add(o.i), j: self.j.add(o.j), k: self.k.add(o.k), w: self.w.add(o.w) }
        }
        #[target_feature(enable = "avx")]
        #[inline]
        fn scale(self, h: f64) -> Q {
            Q { i: self.i.muls(h), j: self.j.muls(h), k: self.k.muls(h), w: self.w.muls(h) }
        }
        #[target_feature(enable = "avx")]
        #[inline]
        fn axpy(self, d: Q, h: f64) -> Q {
            self.add(d.scale(h))
        }
        /// `UnitQuaternion::transform_vector`: t = 2 (q_v × v), then (t q_w + q_v × t) + v.
        #[target_feature(enable = "avx")]
        #[inline]
        fn rotate(self, v: V3) -> V3 {
            let qv = V3 { x: self.i, y: self.j, z: self.k };
            let t = qv.cross(v).scale(2.0);
            let c = qv.cross(t);
            V3 { x: t.x.mul(self.w), y: t.y.mul(self.w), z: t.z.mul(self.w) }.add(c).add(v)
        }
        /// `UnitQuaternion::inverse_transform_vector`: the rotation by the conjugate.
        #[target_feature(enable = "avx")]
        #[inline]
        fn rotate_back(self, v: V3) -> V3 {
            Q { i: self.i.neg(), j: self.j.neg(), k: self.k.neg(), w: self.w }.rotate(v)
        }
        /// nalgebra's `Quaternion × Quaternion` for `self ⊗ (0, ω)`, the zero products
        /// kept (they decide the signs of zeros).
        #[target_feature(enable = "avx")]
        #[inline]
        fn times_pure(self, w: V3) -> Q {
            let (s0, s1, s2, s3) = (self.i, self.j, self.k, self.w);
            let (r0, r1, r2, r3) = (w.x, w.y, w.z, X::splat(0.0));
            Q {
                w: s3.mul(r3).sub(s0.mul(r0)).sub(s1.mul(r1)).sub(s2.mul(r2)),
                i: s3.mul(r0).add(s0.mul(r3)).add(s1.mul(r2)).sub(s2.mul(r1)),
                j: s3.mul(r1).sub(s0.mul(r2)).add(s1.mul(r3)).add(s2.mul(r0)),
                k: s3.mul(r2).add(s0.mul(r1)).sub(s1.mul(r0)).add(s2.mul(r3)),
            }
        }
        /// `UnitQuaternion::from_quaternion`: divided by its norm, nalgebra's 4-vector dot
        /// product ((i² + k²) + (j² + w²)) added to zero.
        #[target_feature(enable = "avx")]
        #[inline]
        fn normalized(self) -> Q {
            let (a, b, c, d) = (self.i.mul(self.i), self.j.mul(self.j), self.k.mul(self.k), self.w.mul(self.w));
            let n = X::splat(0.0).add(a.add(c).add(b.add(d))).sqrt();
            Q { i: self.i.div(n), j: self.j.div(n), k: self.k.div(n), w: self.w.div(n) }
        }
    }

    /// One RK4 stage's derivative for every lane.
    #[derive(Clone, Copy)]
    struct D {
        v: V3,
        a: V3,
        q: Q,
        w: V3,
        rpm: [X; 4],
    }

    /// Eq. (3)–(5) as `Quadrotor::derivative` evaluates them.
    #[target_feature(enable = "avx")]
    #[inline]
    fn derivative(c: &LaneModel, v: V3, q: Q, w: V3, rpm: &[X; 4], ss: &[X; 4]) -> D {
        // Eq. (5): nalgebra's matrix × vector adds the columns' products in order.
        let sq = [rpm[0].mul(rpm[0]), rpm[1].mul(rpm[1]), rpm[2].mul(rpm[2]), rpm[3].mul(rpm[3])];
        let mut row = [X::splat(0.0); 4];
        for (r, out) in row.iter_mut().enumerate() {
            let m = &c.m[r];
            *out = sq[0].muls(m[0]).add(sq[1].muls(m[1])).add(sq[2].muls(m[2])).add(sq[3].muls(m[3]));
        }
        let zero = X::splat(0.0);
        let mut f = V3 { x: zero, y: zero, z: row[0] };
        if let Some(k) = c.drag {
            let vb = q.rotate_back(v);
            f = V3 { x: f.x.sub(vb.x.muls(k[0])), y: f.y.sub(vb.y.muls(k[1])), z: f.z.sub(vb.z.muls(k[2])) };
        }
        let r = q.rotate(f);
        let mass = X::splat(c.mass);
        let a = V3 { x: r.x.div(mass).sub(zero), y: r.y.div(mass).sub(zero), z: r.z.div(mass).sub(X::splat(c.g)) };
        let jw = V3 { x: w.x.muls(c.inertia[0]), y: w.y.muls(c.inertia[1]), z: w.z.muls(c.inertia[2]) };
        let cr = w.cross(jw);
        let w_dot = V3 {
            x: row[1].sub(cr.x).muls(c.inv_inertia[0]),
            y: row[2].sub(cr.y).muls(c.inv_inertia[1]),
            z: row[3].sub(cr.z).muls(c.inv_inertia[2]),
        };
        let q_dot = q.times_pure(w).scale(0.5);
        let mut rpm_dot = [zero; 4];
        if c.tm > 0.0 {
            let tm = X::splat(c.tm);
            for i in 0..4 {
                rpm_dot[i] = ss[i].sub(rpm[i]).div(tm);
            }
        }
        D { v, a, q: q_dot, w: w_dot, rpm: rpm_dot }
    }

    /// The rotor speeds of an RK4 stage: `r + d h`.
    #[target_feature(enable = "avx")]
    #[inline]
    fn stage(r: &[X; 4], d: &[X; 4], h: f64) -> [X; 4] {
        [r[0].add(d[0].muls(h)), r[1].add(d[1].muls(h)), r[2].add(d[2].muls(h)), r[3].add(d[3].muls(h))]
    }

    #[target_feature(enable = "avx")]
    pub(super) fn step(
        c: &LaneModel,
        s: [&RigidBodyState; LANES],
        rpm_ss: [&[f64; 4]; LANES],
        dt: f64,
    ) -> [RigidBodyState; LANES] {
        macro_rules! gather {
            ($($f:tt)+) => {
                X::gather(std::array::from_fn(|l| s[l].$($f)+))
            };
        }
        let p0 = V3 { x: gather!(position_m.x), y: gather!(position_m.y), z: gather!(position_m.z) };
        let v0 = V3 { x: gather!(velocity_mps.x), y: gather!(velocity_mps.y), z: gather!(velocity_mps.z) };
        let q0 = Q {
            i: gather!(attitude.coords[0]),
            j: gather!(attitude.coords[1]),
            k: gather!(attitude.coords[2]),
            w: gather!(attitude.coords[3]),
        };
        let w0 = V3 { x: gather!(body_rate_radps.x), y: gather!(body_rate_radps.y), z: gather!(body_rate_radps.z) };
        let ss = [
            X::gather(std::array::from_fn(|l| rpm_ss[l][0])),
            X::gather(std::array::from_fn(|l| rpm_ss[l][1])),
            X::gather(std::array::from_fn(|l| rpm_ss[l][2])),
            X::gather(std::array::from_fn(|l| rpm_ss[l][3])),
        ];
        let r0 = if c.tm > 0.0 {
            [gather!(rotor_rpm[0]), gather!(rotor_rpm[1]), gather!(rotor_rpm[2]), gather!(rotor_rpm[3])]
        } else {
            ss
        };
        // ((k1 + 2 k2) + 2 k3) + k4, accumulated stage by stage: the order and roundings of
        // the sum written out, with one stage's derivative alive at a time, and the
        // derivative's code once (called from one place, it is inlined).
        let h2 = dt * 0.5;
        let (mut v, mut q, mut w, mut r) = (v0, q0, w0, r0);
        let zero = X::splat(0.0);
        let z3 = V3 { x: zero, y: zero, z: zero };
        let mut sm = D { v: z3, a: z3, q: Q { i: zero, j: zero, k: zero, w: zero }, w: z3, rpm: [zero; 4] };
        for st in 0..4 {
            let k = derivative(c, v, q, w, &r, &ss);
            if st == 0 {
                sm = k;
            } else {
                let g = if st == 3 { 1.0 } else { 2.0 };
                sm = D {
                    v: sm.v.add(k.v.scale(g)),
                    a: sm.a.add(k.a.scale(g)),
                    q: sm.q.add(k.q.scale(g)),
                    w: sm.w.add(k.w.scale(g)),
                    rpm: stage(&sm.rpm, &k.rpm, g),
                };
            }
            let h = if st < 2 { h2 } else { dt };
            v = v0.axpy(k.a, h);
            q = q0.axpy(k.q, h);
            w = w0.axpy(k.w, h);
            r = stage(&r0, &k.rpm, h);
        }
        let (sp, sv, sq, sw, sr) = (sm.v, sm.a, sm.q, sm.w, sm.rpm);
        let h6 = dt / 6.0;
        let p = p0.add(sp.scale(h6)).lanes3();
        let v = v0.add(sv.scale(h6)).lanes3();
        let w = w0.add(sw.scale(h6)).lanes3();
        let q = q0.add(sq.scale(h6)).normalized();
        let (qi, qj, qk, qw) = (q.i.lanes(), q.j.lanes(), q.k.lanes(), q.w.lanes());
        let rpm: [[f64; LANES]; 4] = [
            r0[0].add(sr[0].muls(h6)).lanes(),
            r0[1].add(sr[1].muls(h6)).lanes(),
            r0[2].add(sr[2].muls(h6)).lanes(),
            r0[3].add(sr[3].muls(h6)).lanes(),
        ];
        std::array::from_fn(|l| RigidBodyState {
            position_m: Vec3::new(p[0][l], p[1][l], p[2][l]),
            velocity_mps: Vec3::new(v[0][l], v[1][l], v[2][l]),
            attitude: UnitQuaternion::new_unchecked(Quaternion::new(qw[l], qi[l], qj[l], qk[l])),
            body_rate_radps: Vec3::new(w[0][l], w[1][l], w[2][l]),
            rotor_rpm: [rpm[0][l], rpm[1][l], rpm[2][l], rpm[3][l]],
        })
    }

    impl V3 {
        #[target_feature(enable = "avx")]
        #[inline]
        fn lanes3(self) -> [[f64; LANES]; 3] {
            [self.x.lanes(), self.y.lanes(), self.z.lanes()]
        }
    }
}
