#![allow(clippy::unwrap_used)]

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra as na;

use super::rotation::rpy_matrix;
use super::*;
use crate::expr::{Graph, Id, Node, SymId, SymbolKind};
use crate::tape::Tape;

type M3 = [[f64; 3]; 3];

/// xorshift64*: a small deterministic generator for test data.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in `[lo, hi)`.
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }

    fn unit(&mut self) -> [f64; 3] {
        loop {
            let v = [0; 3].map(|_| self.uniform(-1.0, 1.0));
            let n2: f64 = v.iter().map(|x| x * x).sum();
            if n2 > 1e-2 && n2 <= 1.0 {
                let n = n2.sqrt();
                return v.map(|x| x / n);
            }
        }
    }

    fn rotation(&mut self) -> M3 {
        let a = self.unit();
        let t = self.uniform(-PI, PI);
        axis_angle(a, t)
    }
}

fn na_vec(v: [f64; 3]) -> na::Vector3<f64> {
    na::Vector3::new(v[0], v[1], v[2])
}

fn na_mat(m: &M3) -> na::Matrix3<f64> {
    na::Matrix3::from_fn(|i, j| m[i][j])
}

fn from_na(m: &na::Matrix3<f64>) -> M3 {
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(i, j)]))
}

/// The rotation by `t` about the unit axis `a`, by nalgebra.
fn axis_angle(a: [f64; 3], t: f64) -> M3 {
    let axis = na::Unit::new_unchecked(na_vec(a));
    from_na(na::Rotation3::from_axis_angle(&axis, t).matrix())
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn flat(m: &M3) -> Vec<f64> {
    m.iter().flatten().copied().collect()
}

/// A graph with named parameter symbols, and a value vector for them.
struct Bench {
    g: Graph,
    values: Vec<f64>,
}

impl Bench {
    fn new() -> Self {
        Bench {
            g: Graph::new(),
            values: Vec::new(),
        }
    }

    fn sym(&mut self, name: &str, kind: SymbolKind) -> (SymId, Id) {
        let s = self.g.symbol(name, kind, None).unwrap();
        (s, self.g.sym(s))
    }

    fn param(&mut self, name: &str) -> (SymId, Id) {
        self.sym(name, SymbolKind::Parameter)
    }

    fn vector(&mut self, name: &str) -> ([SymId; 3], Vector3) {
        let p = [0, 1, 2].map(|i| self.param(&format!("{name}{i}")));
        (p.map(|x| x.0), Vector3(p.map(|x| x.1)))
    }

    fn matrix(&mut self, name: &str) -> ([[SymId; 3]; 3], Rotation) {
        let p = [0, 1, 2].map(|i| [0, 1, 2].map(|j| self.param(&format!("{name}{i}{j}"))));
        (
            p.map(|r| r.map(|x| x.0)),
            Rotation(p.map(|r| r.map(|x| x.1))),
        )
    }

    fn set(&mut self, s: SymId, v: f64) {
        if self.values.len() < self.g.symbols().len() {
            self.values.resize(self.g.symbols().len(), 0.0);
        }
        self.values[s.index()] = v;
    }

    fn set_vector(&mut self, s: &[SymId; 3], v: [f64; 3]) {
        for i in 0..3 {
            self.set(s[i], v[i]);
        }
    }

    fn set_matrix(&mut self, s: &[[SymId; 3]; 3], m: &M3) {
        for i in 0..3 {
            for j in 0..3 {
                self.set(s[i][j], m[i][j]);
            }
        }
    }

    fn tape(&self, outs: &[Id]) -> Tape {
        Tape::compile(&self.g, outs)
    }

    fn eval(&mut self, tape: &mut Tape) -> Vec<f64> {
        self.values.resize(self.g.symbols().len(), 0.0);
        let mut out = vec![0.0; tape.n_outputs()];
        tape.eval(&self.values, &mut out).unwrap();
        out
    }
}

fn rot_ids(r: &Rotation) -> Vec<Id> {
    r.0.iter().flatten().copied().collect()
}

fn frame_ids(f: &Frame) -> Vec<Id> {
    let mut v = rot_ids(&f.rot);
    v.extend(f.pos.0);
    v
}

#[test]
fn vector_operations_match_nalgebra() {
    let mut b = Bench::new();
    let (sa, a) = b.vector("a");
    let (sb, v) = b.vector("b");
    let (ss, s) = b.param("s");
    let g = &mut b.g;
    let mut outs = Vec::new();
    outs.extend(a.add(g, &v).0);
    outs.extend(a.sub(g, &v).0);
    outs.extend(a.neg(g).0);
    outs.extend(a.scale(g, s).0);
    outs.extend(a.cross(g, &v).0);
    outs.extend(a.normalized(g).0);
    outs.push(a.dot(g, &v));
    outs.push(a.squared_norm(g));
    outs.push(a.norm(g));
    let mut tape = b.tape(&outs);
    let mut rng = Rng::new(1);
    for _ in 0..200 {
        let x = [0; 3].map(|_| rng.uniform(-3.0, 3.0));
        let y = [0; 3].map(|_| rng.uniform(-3.0, 3.0));
        let k = rng.uniform(-2.0, 2.0);
        b.set_vector(&sa, x);
        b.set_vector(&sb, y);
        b.set(ss, k);
        let got = b.eval(&mut tape);
        let (nx, ny) = (na_vec(x), na_vec(y));
        let mut want = Vec::new();
        want.extend((nx + ny).iter());
        want.extend((nx - ny).iter());
        want.extend((-nx).iter());
        want.extend((nx * k).iter());
        want.extend(nx.cross(&ny).iter());
        want.extend(nx.normalize().iter());
        want.push(nx.dot(&ny));
        want.push(nx.norm_squared());
        want.push(nx.norm());
        assert!(max_abs_diff(&got, &want) < 1e-12, "{got:?} vs {want:?}");
    }
}

#[test]
fn vector_constants_fold() {
    let mut g = Graph::new();
    let x = Vector3::unit_x(&mut g);
    let y = Vector3::unit_y(&mut g);
    let z = Vector3::unit_z(&mut g);
    assert_eq!(x.cross(&mut g, &y), z);
    assert_eq!(y.cross(&mut g, &z), x);
    assert_eq!(z.cross(&mut g, &x), y);
    let d = x.dot(&mut g, &y);
    assert_eq!(g.as_const(d), Some(0.0));
    let n = z.norm(&mut g);
    assert_eq!(g.as_const(n), Some(1.0));
    let zero = Vector3::zero(&mut g);
    assert_eq!(zero.add(&mut g, &x), x);
    assert_eq!((x.x(), x.y(), x.z()), (x.0[0], x.0[1], x.0[2]));
    assert_eq!(Vector3::new(x.x(), x.y(), x.z()), x);
}

#[test]
fn rotation_compose_apply_inverse_match_nalgebra() {
    let mut b = Bench::new();
    let (sa, ra) = b.matrix("a");
    let (sb, rb) = b.matrix("b");
    let (sv, v) = b.vector("v");
    let g = &mut b.g;
    let mut outs = rot_ids(&ra.compose(g, &rb));
    outs.extend(ra.apply(g, &v).0);
    outs.extend(rot_ids(&ra.inverse()));
    outs.extend(ra.transpose().apply(g, &v).0);
    let cols = [ra.unit_x(), ra.unit_y(), ra.unit_z()];
    assert_eq!(Rotation::from_columns(cols[0], cols[1], cols[2]), ra);
    assert_eq!(ra.col(1), cols[1]);
    assert_eq!(ra.row(2), Vector3(ra.0[2]));
    let id = Rotation::identity(g);
    assert_eq!(ra.compose(g, &id), ra);
    assert_eq!(id.compose(g, &ra), ra);
    let mut tape = b.tape(&outs);
    let mut rng = Rng::new(2);
    for _ in 0..200 {
        let (ma, mb) = (rng.rotation(), rng.rotation());
        let x = [0; 3].map(|_| rng.uniform(-3.0, 3.0));
        b.set_matrix(&sa, &ma);
        b.set_matrix(&sb, &mb);
        b.set_vector(&sv, x);
        let got = b.eval(&mut tape);
        let (na_a, na_b) = (na_mat(&ma), na_mat(&mb));
        let mut want = flat(&from_na(&(na_a * na_b)));
        want.extend((na_a * na_vec(x)).iter());
        let inv = na::Rotation3::from_matrix_unchecked(na_a).inverse();
        want.extend(flat(&from_na(inv.matrix())));
        want.extend((inv * na_vec(x)).iter());
        assert!(max_abs_diff(&got, &want) < 1e-12);
    }
}

#[test]
fn frame_compose_inverse_apply_match_nalgebra() {
    let mut b = Bench::new();
    let (sra, ra) = b.matrix("a");
    let (spa, pa) = b.vector("pa");
    let (srb, rb) = b.matrix("b");
    let (spb, pb) = b.vector("pb");
    let (sv, v) = b.vector("v");
    let fa = Frame::new(ra, pa);
    let fb = Frame::new(rb, pb);
    assert_eq!((fa.rotation(), fa.origin()), (ra, pa));
    let g = &mut b.g;
    let mut outs = frame_ids(&fa.compose(g, &fb));
    outs.extend(frame_ids(&fa.inverse(g)));
    outs.extend(fa.apply_point(g, &v).0);
    outs.extend(fa.apply_vector(g, &v).0);
    let inv = fa.inverse(g);
    outs.extend(frame_ids(&fa.compose(g, &inv)));
    let id = Frame::identity(g);
    assert_eq!(fa.compose(g, &id), fa);
    assert_eq!(id.compose(g, &fa), fa);
    let t = Frame::translation(g, pa);
    let r = Frame::from_rotation(g, ra);
    assert_eq!(t.compose(g, &r), fa);
    let mut tape = b.tape(&outs);
    let mut rng = Rng::new(3);
    let iso = |m: &M3, p: [f64; 3]| {
        let r = na::Rotation3::from_matrix_unchecked(na_mat(m));
        na::Isometry3::from_parts(na::Translation3::from(na_vec(p)), r.into())
    };
    let iso_ids = |f: &na::Isometry3<f64>| {
        let mut v = flat(&from_na(f.rotation.to_rotation_matrix().matrix()));
        v.extend(f.translation.vector.iter());
        v
    };
    for _ in 0..200 {
        let (ma, mb) = (rng.rotation(), rng.rotation());
        let p = [0; 3].map(|_| rng.uniform(-2.0, 2.0));
        let q = [0; 3].map(|_| rng.uniform(-2.0, 2.0));
        let x = [0; 3].map(|_| rng.uniform(-2.0, 2.0));
        b.set_matrix(&sra, &ma);
        b.set_matrix(&srb, &mb);
        b.set_vector(&spa, p);
        b.set_vector(&spb, q);
        b.set_vector(&sv, x);
        let got = b.eval(&mut tape);
        let (a, bb) = (iso(&ma, p), iso(&mb, q));
        // nalgebra's unit quaternions round the matrices slightly.
        let mut want = iso_ids(&(a * bb));
        want.extend(iso_ids(&a.inverse()));
        want.extend((a * na::Point3::from(na_vec(x))).coords.iter());
        want.extend((a * na_vec(x)).iter());
        want.extend(flat(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]));
        want.extend([0.0; 3]);
        let err = max_abs_diff(&got, &want);
        assert!(err < 1e-12, "{err:e}");
    }
}

#[test]
fn rot_axis_matches_nalgebra() {
    let mut b = Bench::new();
    let (sa, a) = b.vector("a");
    let (st, t) = b.param("angle");
    let g = &mut b.g;
    let mut outs = rot_ids(&Rotation::rot_axis(g, &a, t));
    outs.extend(rot_ids(&Rotation::rot_x(g, t)));
    outs.extend(rot_ids(&Rotation::rot_y(g, t)));
    outs.extend(rot_ids(&Rotation::rot_z(g, t)));
    let mut tape = b.tape(&outs);
    let mut rng = Rng::new(4);
    for _ in 0..300 {
        let axis = rng.unit();
        let angle = rng.uniform(-2.0 * PI, 2.0 * PI);
        b.set_vector(&sa, axis);
        b.set(st, angle);
        let got = b.eval(&mut tape);
        let mut want = flat(&axis_angle(axis, angle));
        for e in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] {
            want.extend(flat(&axis_angle(e, angle)));
        }
        assert!(max_abs_diff(&got, &want) < 1e-12);
    }
}

#[test]
fn rot_axis_with_constant_unit_axis_is_the_elementary_rotation() {
    let mut g = Graph::new();
    let q = g.symbol("q", SymbolKind::Joint, None).unwrap();
    let q = g.sym(q);
    let x = Vector3::unit_x(&mut g);
    let y = Vector3::unit_y(&mut g);
    let z = Vector3::unit_z(&mut g);
    let rx = Rotation::rot_x(&mut g, q);
    let ry = Rotation::rot_y(&mut g, q);
    let rz = Rotation::rot_z(&mut g, q);
    let n = g.len();
    assert_eq!(Rotation::rot_axis(&mut g, &z, q), rz);
    assert_eq!(Rotation::rot_axis(&mut g, &x, q), rx);
    assert_eq!(Rotation::rot_axis(&mut g, &y, q), ry);
    // Not even a dead `1 - cos q` node was added.
    assert_eq!(g.len(), n);
    // A negated axis is the transpose, without a `neg` of the angle (only
    // the constants -1 and -0 of the axis itself are new).
    let nz = z.neg(&mut g);
    let n = g.len();
    assert_eq!(Rotation::rot_axis(&mut g, &nz, q), rz.transpose());
    assert_eq!(g.len(), n);
}

#[test]
fn from_rpy_matches_nalgebra_and_round_trips() {
    let mut b = Bench::new();
    let (sr, r) = b.param("roll");
    let (sp, p) = b.param("pitch");
    let (sy, y) = b.param("yaw");
    let g = &mut b.g;
    let rot = Rotation::from_rpy(g, r, p, y);
    let mut outs = rot_ids(&rot);
    outs.extend(rot.rpy(g));
    let (_, m) = b.matrix("m");
    let from_matrix = m.rpy(&mut b.g);
    let rebuilt = Rotation::from_rpy(&mut b.g, from_matrix[0], from_matrix[1], from_matrix[2]);
    let mut tape = b.tape(&outs);
    let mut rng = Rng::new(5);
    for _ in 0..500 {
        let angles = [
            rng.uniform(-PI, PI),
            rng.uniform(-FRAC_PI_2 + 1e-6, FRAC_PI_2 - 1e-6),
            rng.uniform(-PI, PI),
        ];
        b.set(sr, angles[0]);
        b.set(sp, angles[1]);
        b.set(sy, angles[2]);
        let got = b.eval(&mut tape);
        let na_r = na::Rotation3::from_euler_angles(angles[0], angles[1], angles[2]);
        let want = flat(&from_na(na_r.matrix()));
        assert!(max_abs_diff(&got[..9], &want) < 1e-12);
        assert!(
            max_abs_diff(&got[9..], &angles) < 1e-12,
            "{got:?} {angles:?}"
        );
        let m = rpy_matrix(angles[0], angles[1], angles[2]);
        assert!(max_abs_diff(&flat(&m), &want) < 1e-12);
    }
    // Gimbal lock: the angles are not unique, the rebuilt matrix must match.
    let (sm, _) = b.matrix("m");
    let mut outs = rot_ids(&rebuilt);
    outs.extend(from_matrix);
    let mut tape = b.tape(&outs);
    for pitch in [FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2 - 1e-13, 0.3] {
        for _ in 0..20 {
            let m = rpy_matrix(rng.uniform(-PI, PI), pitch, rng.uniform(-PI, PI));
            b.set_matrix(&sm, &m);
            let got = b.eval(&mut tape);
            assert!(max_abs_diff(&got[..9], &flat(&m)) < 1e-12, "{pitch}");
            assert!((got[10] - pitch).abs() < 1e-12);
        }
    }
}

#[test]
fn from_origin_is_constant_and_folds() {
    let mut g = Graph::new();
    let q = g.symbol("q", SymbolKind::Joint, None).unwrap();
    let q = g.sym(q);
    let rz = Rotation::rot_z(&mut g, q);
    let joint = Frame::from_rotation(&mut g, rz);
    let zero = Frame::from_origin(&mut g, [0.0, -0.0, 0.0], [0.0, -0.0, 0.0]);
    assert_eq!(zero, Frame::identity(&mut g));
    assert_eq!(zero.compose(&mut g, &joint), joint);
    let o = Frame::from_origin(&mut g, [0.1, 0.2, 0.3], [0.4, -0.5, 2.0]);
    let want = na::Rotation3::from_euler_angles(0.4, -0.5, 2.0);
    for i in 0..3 {
        for j in 0..3 {
            let v = g.as_const(o.rot.0[i][j]).unwrap();
            assert!((v - want[(i, j)]).abs() < 1e-15);
        }
    }
    assert_eq!(
        o.pos.0.map(|p| g.as_const(p)),
        [Some(0.1), Some(0.2), Some(0.3)]
    );
    // A translation-only origin composed with the joint keeps the joint's
    // rotation nodes untouched.
    let t = Frame::from_origin(&mut g, [0.0, 0.0, 0.5], [0.0; 3]);
    let f = t.compose(&mut g, &joint);
    assert_eq!(f.rot, rz);
    assert_eq!(
        f.pos.0.map(|p| g.as_const(p)),
        [Some(0.0), Some(0.0), Some(0.5)]
    );
}

/// The nine matrix symbols and the rotation vector (plus its rebuilt
/// rotation) of a symbolic matrix.
fn rotation_vector_bench() -> (Bench, [[SymId; 3]; 3], Tape) {
    let mut b = Bench::new();
    let (sm, m) = b.matrix("m");
    let w = m.rotation_vector(&mut b.g);
    let back = Rotation::from_rotation_vector(&mut b.g, &w);
    let mut outs = w.0.to_vec();
    outs.extend(rot_ids(&back));
    let tape = b.tape(&outs);
    (b, sm, tape)
}

/// Axes used at special angles: coordinate axes, their negatives, a
/// diagonal and random ones.
fn test_axes(rng: &mut Rng) -> Vec<[f64; 3]> {
    let d = 1.0 / 3f64.sqrt();
    let mut axes = vec![
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [-1.0, 0.0, 0.0],
        [0.0, 0.0, -1.0],
        [d, d, d],
        [d, -d, d],
    ];
    axes.extend((0..40).map(|_| rng.unit()));
    axes
}

#[test]
fn rotation_vector_is_accurate_at_special_angles() {
    let (mut b, sm, mut tape) = rotation_vector_bench();
    let mut rng = Rng::new(6);
    let axes = test_axes(&mut rng);
    let groups: [(&str, &[f64]); 3] = [
        (
            "near 0",
            &[0.0, 1e-12, 1e-9, 1e-6, 1e-4, 0.999e-3, 1e-3, 1.001e-3],
        ),
        (
            "middle",
            &[
                0.1,
                1.0,
                FRAC_PI_2 - 1e-9,
                FRAC_PI_2,
                FRAC_PI_2 + 1e-9,
                2.0,
                3.0,
            ],
        ),
        ("near pi", &[PI - 1e-3, PI - 1e-6, PI - 1e-9, PI - 1e-12]),
    ];
    for (name, angles) in groups {
        let mut worst: f64 = 0.0;
        for &t in angles {
            for &a in &axes {
                b.set_matrix(&sm, &axis_angle(a, t));
                let got = b.eval(&mut tape);
                let want = a.map(|x| x * t);
                let err = max_abs_diff(&got[..3], &want);
                assert!(err < 1e-12, "{name}: angle {t}, axis {a:?}: {err:e}");
                worst = worst.max(err);
            }
        }
        eprintln!("rotation_vector max error {name}: {worst:e}");
    }
    // Exactly pi (to f64 rounding of the matrix) and exact half turns:
    // either sign, so compare the angle and the rebuilt rotation.
    let mut worst: f64 = 0.0;
    let mut half_turns: Vec<M3> = axes.iter().map(|&a| axis_angle(a, PI)).collect();
    half_turns.push([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]);
    half_turns.push([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]);
    half_turns.push([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]);
    for m in &half_turns {
        b.set_matrix(&sm, m);
        let got = b.eval(&mut tape);
        let n = got[..3].iter().map(|x| x * x).sum::<f64>().sqrt();
        worst = worst.max((n - PI).abs());
        let w = na_vec(got[..3].try_into().unwrap());
        let rebuilt = flat(&from_na(na::Rotation3::new(w).matrix()));
        worst = worst.max(max_abs_diff(&rebuilt, &flat(m)));
        worst = worst.max(max_abs_diff(&got[3..], &flat(m)));
    }
    assert!(worst < 1e-12, "{worst:e}");
    eprintln!("rotation_vector max error at pi (angle, rebuilt R): {worst:e}");
    // The identity, exactly.
    b.set_matrix(&sm, &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    assert_eq!(&b.eval(&mut tape)[..3], &[0.0; 3]);
}

#[test]
fn rotation_vector_matches_nalgebra_scaled_axis() {
    let (mut b, sm, mut tape) = rotation_vector_bench();
    let mut rng = Rng::new(7);
    let mut worst: f64 = 0.0;
    let mut worst_exact: f64 = 0.0;
    for _ in 0..2000 {
        let a = rng.unit();
        let t = rng.uniform(0.0, PI);
        let m = axis_angle(a, t);
        b.set_matrix(&sm, &m);
        let got = b.eval(&mut tape);
        worst_exact = worst_exact.max(max_abs_diff(&got[..3], &a.map(|x| x * t)));
        // nalgebra's angle is acos((trace - 1)/2): only accurate (to
        // about 1e-16 / sin(angle)) away from 0 and pi.
        if t > 1e-2 && t < PI - 1e-2 {
            let r = na::Rotation3::from_matrix_unchecked(na_mat(&m));
            let want: Vec<f64> = r.scaled_axis().iter().copied().collect();
            let err = max_abs_diff(&got[..3], &want);
            assert!(err < 1e-12, "angle {t}: {err:e}");
            worst = worst.max(err);
        }
        // Round trip through the exponential map.
        assert!(max_abs_diff(&got[3..], &flat(&m)) < 1e-12);
    }
    assert!(worst_exact < 1e-12);
    eprintln!(
        "rotation_vector random: max error vs axis*angle {worst_exact:e}, vs nalgebra {worst:e}"
    );
}

#[test]
fn from_rotation_vector_matches_nalgebra() {
    let mut b = Bench::new();
    let (sw, w) = b.vector("w");
    let r = Rotation::from_rotation_vector(&mut b.g, &w);
    let mut tape = b.tape(&rot_ids(&r));
    let mut rng = Rng::new(8);
    for scale in [0.0, 1e-12, 1e-6, 9.9e-3, 1.01e-2, 0.5, 2.0, 3.1, 6.0] {
        for _ in 0..50 {
            let v = rng.unit().map(|x| x * scale);
            b.set_vector(&sw, v);
            let got = b.eval(&mut tape);
            let want = flat(&from_na(na::Rotation3::new(na_vec(v)).matrix()));
            let err = max_abs_diff(&got, &want);
            assert!(err < 1e-12, "|w| = {scale}: {err:e}");
        }
    }
}

/// The inverse of the right Jacobian of SO(3) at `w`:
/// `I + [w]x / 2 + (1/t^2 - (1 + cos t) / (2 t sin t)) [w]x^2`, with
/// `(1 + cos t) / sin t = cot(t/2)` (no cancellation near pi).
fn right_jacobian_inverse(w: na::Vector3<f64>) -> na::Matrix3<f64> {
    let t = w.norm();
    let k = if t < 1e-4 {
        1.0 / 12.0 + t * t / 720.0
    } else {
        1.0 / (t * t) - (t / 2.0).cos() / (2.0 * t * (t / 2.0).sin())
    };
    let wx = w.cross_matrix();
    na::Matrix3::identity() + wx * 0.5 + wx * wx * k
}

/// `d rotation_vector(R0 rot_axis(axis, q)) / dq` at `q = 0` against central
/// differences, for `R0 = rot(a, t)` with random `a` and the given `t`.
#[test]
fn rotation_vector_derivatives_match_finite_differences() {
    let mut b = Bench::new();
    let (sm, m) = b.matrix("m");
    let (sa, axis) = b.vector("axis");
    let (sq, q) = b.sym("q", SymbolKind::Joint);
    let g = &mut b.g;
    let dr = Rotation::rot_axis(g, &axis, q);
    let r = m.compose(g, &dr);
    let w = r.rotation_vector(g);
    let dw = w.0.map(|c| g.derivative(c, sq));
    let mut outs = w.0.to_vec();
    outs.extend(dw);
    let mut tape = b.tape(&outs);
    let mut rng = Rng::new(9);
    let h = 1e-6;
    let mut report = Vec::new();
    for t in [
        0.0,
        1e-9,
        1e-6,
        0.999e-3,
        1.001e-3,
        0.5,
        FRAC_PI_2 - 1e-7,
        FRAC_PI_2,
        FRAC_PI_2 + 1e-7,
        2.5,
        PI - 1e-2,
        PI - 1e-3,
    ] {
        let mut worst: f64 = 0.0;
        let mut worst_exact: f64 = 0.0;
        for _ in 0..30 {
            let (a, d) = (rng.unit(), rng.unit());
            b.set_matrix(&sm, &axis_angle(a, t));
            b.set_vector(&sa, d);
            let mut at = |b: &mut Bench, qv: f64| {
                b.set(sq, qv);
                b.eval(&mut tape)
            };
            let plus = at(&mut b, h);
            let minus = at(&mut b, -h);
            let got = at(&mut b, 0.0);
            let fd: Vec<f64> = (0..3).map(|i| (plus[i] - minus[i]) / (2.0 * h)).collect();
            assert!(got.iter().all(|x| x.is_finite()));
            let err = max_abs_diff(&got[3..], &fd);
            assert!(err < 1e-6, "angle {t}: {:?} vs {fd:?}", &got[3..]);
            worst = worst.max(err);
            // Closed form: d log(R0 exp(q d)) / dq = Jr^-1(w) d.
            let exact = right_jacobian_inverse(na_vec(a) * t) * na_vec(d);
            let err = max_abs_diff(&got[3..], exact.as_slice());
            assert!(err < 1e-12, "angle {t}: {:?} vs {exact:?}", &got[3..]);
            worst_exact = worst_exact.max(err);
        }
        report.push(format!("{t}: {worst:.1e} (closed form {worst_exact:.1e})"));
    }
    eprintln!(
        "rotation_vector derivative, max |analytic - central FD| by angle: {}",
        report.join(", ")
    );
    // Closer to pi than the difference step: the closed form only.
    let mut report = Vec::new();
    for t in [PI - 1e-6, PI - 1e-9, PI - 1e-12] {
        let mut worst: f64 = 0.0;
        for _ in 0..30 {
            let (a, d) = (rng.unit(), rng.unit());
            b.set_matrix(&sm, &axis_angle(a, t));
            b.set_vector(&sa, d);
            b.set(sq, 0.0);
            let got = b.eval(&mut tape);
            let exact = right_jacobian_inverse(na_vec(a) * t) * na_vec(d);
            let err = max_abs_diff(&got[3..], exact.as_slice());
            assert!(err < 1e-12, "angle {t}: {:?} vs {exact:?}", &got[3..]);
            worst = worst.max(err);
        }
        report.push(format!("pi - {:.0e}: {worst:.1e}", PI - t));
    }
    eprintln!(
        "rotation_vector derivative vs closed form: {}",
        report.join(", ")
    );
    // At exactly a symmetric half turn the map is not differentiable, but
    // the derivative is finite.
    b.set_matrix(&sm, &[[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]);
    b.set_vector(&sa, [0.0, 0.0, 1.0]);
    b.set(sq, 0.0);
    assert!(b.eval(&mut tape).iter().all(|x| x.is_finite()));
}

#[test]
fn rotation_vector_derivative_at_identity_is_the_axis() {
    // Symbolic axis.
    let mut b = Bench::new();
    let (sa, axis) = b.vector("axis");
    let (sq, q) = b.sym("q", SymbolKind::Joint);
    let g = &mut b.g;
    let w = Rotation::rot_axis(g, &axis, q).rotation_vector(g);
    let mut outs = w.0.to_vec();
    outs.extend(w.0.map(|c| g.derivative(c, sq)));
    let mut tape = b.tape(&outs);
    let mut rng = Rng::new(10);
    for _ in 0..50 {
        let a = rng.unit();
        b.set_vector(&sa, a);
        b.set(sq, 0.0);
        let got = b.eval(&mut tape);
        assert_eq!(&got[..3], &[0.0; 3]);
        assert!(max_abs_diff(&got[3..], &a) < 1e-15, "{got:?} {a:?}");
    }
    // Constant axes (the folded path), through the exponential map too.
    let mut b = Bench::new();
    let (sq, q) = b.sym("q", SymbolKind::Joint);
    let mut outs = Vec::new();
    let axes = [[0.0, 0.0, 1.0], [0.6, 0.0, -0.8], [0.48, 0.6, 0.64]];
    for a in axes {
        let g = &mut b.g;
        let av = Vector3::constant(g, a);
        let w = Rotation::rot_axis(g, &av, q).rotation_vector(g);
        outs.extend(w.0.map(|c| g.derivative(c, sq)));
        let e = av.scale(g, q);
        let back = Rotation::from_rotation_vector(g, &e);
        let w2 = back.rotation_vector(g);
        outs.extend(w2.0.map(|c| g.derivative(c, sq)));
    }
    let mut tape = b.tape(&outs);
    b.set(sq, 0.0);
    let got = b.eval(&mut tape);
    let want: Vec<f64> = axes
        .iter()
        .flat_map(|a| a.iter().chain(a))
        .copied()
        .collect();
    assert!(max_abs_diff(&got, &want) < 1e-15, "{got:?}");
}

#[test]
fn from_rotation_vector_derivatives_match_finite_differences() {
    let mut b = Bench::new();
    let (sw, w) = b.vector("w");
    let (sd, d) = b.vector("d");
    let (sq, q) = b.sym("q", SymbolKind::Joint);
    let g = &mut b.g;
    let dq = d.scale(g, q);
    let wq = w.add(g, &dq);
    let r = Rotation::from_rotation_vector(g, &wq);
    let ids = rot_ids(&r);
    let mut outs = ids.clone();
    outs.extend(ids.iter().map(|&c| g.derivative(c, sq)));
    let mut tape = b.tape(&outs);
    let mut rng = Rng::new(11);
    let h = 1e-6;
    for scale in [0.0, 1e-8, 1e-3, 1e-2, 0.3, 2.0, 3.1] {
        for _ in 0..20 {
            b.set_vector(&sw, rng.unit().map(|x| x * scale));
            b.set_vector(&sd, rng.unit());
            b.set(sq, h);
            let plus = b.eval(&mut tape);
            b.set(sq, -h);
            let minus = b.eval(&mut tape);
            b.set(sq, 0.0);
            let got = b.eval(&mut tape);
            let fd: Vec<f64> = (0..9).map(|i| (plus[i] - minus[i]) / (2.0 * h)).collect();
            assert!(max_abs_diff(&got[9..], &fd) < 1e-6, "|w| = {scale}");
        }
    }
}

#[test]
fn rotation_vector_node_count() {
    let mut g = Graph::new();
    let e = [0, 1, 2].map(|i| {
        [0, 1, 2].map(|j| {
            let s = g
                .symbol(&format!("m{i}{j}"), SymbolKind::Parameter, None)
                .unwrap();
            g.sym(s)
        })
    });
    let before = g.len();
    let w = Rotation(e).rotation_vector(&mut g);
    let added = g.len() - before;
    let cone = g.cone(&w.0);
    let ops = cone
        .iter()
        .filter(|&&id| !matches!(g.node(id), Node::Const(_) | Node::Sym(_)))
        .count();
    let cone = cone.len();
    eprintln!(
        "rotation_vector: {added} nodes added, cone of {cone} nodes (9 symbols), {ops} operations"
    );
    assert!(cone <= 100, "{cone}");
    // The same call again adds nothing (hash-consing).
    assert_eq!(Rotation(e).rotation_vector(&mut g), w);
    assert_eq!(g.len(), before + added);
    // A constant matrix folds to three constants.
    let c = Rotation::constant(&mut g, axis_angle([0.6, 0.0, 0.8], 2.0));
    let wc = c.rotation_vector(&mut g);
    for (k, want) in wc.0.iter().zip([1.2, 0.0, 1.6]) {
        assert!((g.as_const(*k).unwrap() - want).abs() < 1e-15);
    }
}

/// `Rotation::from_quaternion` and `quaternion` against nalgebra's unit
/// quaternions (ROS order x, y, z, w; `w >= 0` on the way out), at random
/// rotations and at half turns and the identity, where the branch changes.
#[test]
fn quaternions_match_nalgebra() {
    let mut b = Bench::new();
    let (sq, q3) = b.vector("q");
    let (sw, w) = b.param("qw");
    let r = Rotation::from_quaternion(&mut b.g, q3.0[0], q3.0[1], q3.0[2], w);
    let (sm, m) = b.matrix("m");
    let back = m.quaternion(&mut b.g);
    let mut outs = rot_ids(&r);
    outs.extend(back);
    let mut tape = b.tape(&outs);
    let mut rng = Rng::new(17);
    let mut angles: Vec<f64> = (0..200).map(|_| rng.uniform(0.0, PI)).collect();
    angles.extend([
        0.0,
        1e-9,
        PI - 1e-9,
        PI,
        2.0 * (0.1f64).acos(),
        2.0 * (0.1f64).acos() + 1e-9,
    ]);
    let mut worst: f64 = 0.0;
    for t in angles {
        let a = rng.unit();
        let uq = na::UnitQuaternion::from_axis_angle(&na::Unit::new_normalize(na_vec(a)), t);
        let c = uq.coords; // (x, y, z, w)
        // A scaled quaternion is the same rotation.
        let s = rng.uniform(0.5, 2.0);
        b.set_vector(&sq, [c[0] * s, c[1] * s, c[2] * s]);
        b.set(sw, c[3] * s);
        let rm = from_na(uq.to_rotation_matrix().matrix());
        b.set_matrix(&sm, &rm);
        let got = b.eval(&mut tape);
        worst = worst.max(max_abs_diff(&got[..9], &flat(&rm)));
        // The same quaternion with w >= 0 (at w = 0 either sign).
        let sign = if c[3] < 0.0 { -1.0 } else { 1.0 };
        let want = [c[0] * sign, c[1] * sign, c[2] * sign, c[3] * sign];
        let err = max_abs_diff(&got[9..], &want);
        let flipped = max_abs_diff(&got[9..], &want.map(|x| -x));
        let e = if c[3].abs() < 1e-9 {
            err.min(flipped)
        } else {
            err
        };
        assert!(e < 1e-8, "angle {t}: {:?} vs {want:?}", &got[9..]);
        worst = worst.max(e);
    }
    eprintln!("quaternions vs nalgebra: worst {worst:e}");
    assert!(worst < 1e-8);
}
