#![allow(clippy::unwrap_used)]

use super::*;

fn joint(g: &mut Graph, name: &str) -> Id {
    let s = g.symbol(name, SymbolKind::Joint, None).unwrap();
    g.sym(s)
}

#[test]
fn identical_subexpressions_share_one_node() {
    let mut g = Graph::new();
    let x = joint(&mut g, "x");
    let y = joint(&mut g, "y");
    let a = g.add(x, y);
    let b = g.add(y, x);
    assert_eq!(a, b);
    let n = g.len();
    let s1 = g.sin(a);
    let s2 = g.sin(b);
    assert_eq!(s1, s2);
    assert_eq!(g.len(), n + 1);
}

#[test]
fn children_precede_parents() {
    let mut g = Graph::new();
    let x = joint(&mut g, "x");
    let y = joint(&mut g, "y");
    let s = g.sin(x);
    let m = g.mul(s, y);
    let c = g.conditional(m, x, y);
    for (i, _) in g.nodes().iter().enumerate() {
        let id = Id(i as u32);
        for ch in g.children(id) {
            assert!(ch < id);
        }
    }
    assert!(c > m && m > s);
}

#[test]
fn identities() {
    let mut g = Graph::new();
    let x = joint(&mut g, "x");
    let zero = g.constant(0.0);
    let nzero = g.constant(-0.0);
    let one = g.constant(1.0);
    let m1 = g.constant(-1.0);
    assert_eq!(g.add(x, zero), x);
    assert_eq!(g.add(nzero, x), x);
    assert_eq!(g.sub(x, zero), x);
    assert_eq!(g.mul(x, one), x);
    assert_eq!(g.mul(zero, x), zero);
    assert_eq!(g.mul(x, nzero), zero);
    assert_eq!(g.div(x, one), x);
    assert_eq!(g.div(zero, x), zero);
    assert_eq!(g.sub(x, x), zero);
    let nx = g.neg(x);
    assert_eq!(g.mul(x, m1), nx);
    assert_eq!(g.neg(nx), x);
    let y = joint(&mut g, "y");
    let ny = g.neg(y);
    let s = g.sub(x, y);
    assert_eq!(g.add(x, ny), s);
    let a = g.add(x, y);
    assert_eq!(g.sub(x, ny), a);
    assert_eq!(g.pow(x, 1.0), x);
    assert_eq!(g.pow(x, 0.0), one);
    let sq = g.sqr(x);
    assert_eq!(g.pow(x, 2.0), sq);
    assert_eq!(g.mul(x, x), sq);
    assert_eq!(g.sqr(nx), sq);
    assert_eq!(g.conditional(one, x, y), x);
    assert_eq!(g.conditional(m1, x, y), y);
    assert_eq!(g.conditional(zero, x, y), x);
    assert_eq!(g.conditional(nzero, x, y), x, "-0.0 >= 0 holds");
    assert_eq!(g.conditional(y, x, x), x);
    let mc = g.make_constant(x);
    assert_eq!(g.make_constant(mc), mc);
    assert_eq!(g.make_constant(one), one);
}

#[test]
fn constant_folding_is_ieee_exact() {
    let mut g = Graph::new();
    let two = g.constant(2.0);
    let three = g.constant(3.0);
    let p = g.mul(two, three);
    assert_eq!(g.as_const(p), Some(6.0));
    let s = g.sin(three);
    assert_eq!(g.as_const(s), Some(libm::sin(3.0)));
    let m1 = g.constant(-1.0);
    let l = g.log(m1);
    assert!(g.as_const(l).unwrap().is_nan());
    let nz = g.constant(-0.0);
    let one = g.constant(1.0);
    let inf = g.div(one, nz);
    assert_eq!(g.as_const(inf), Some(f64::NEG_INFINITY));
    // Signed zeros are distinct constants; all NaNs are one.
    assert_ne!(g.constant(0.0), nz);
    let nan2 = g.constant(-f64::NAN);
    assert_eq!(l, nan2);
    let t = g.constant(10.0);
    let wrapped = g.angle_diff(t, nz);
    let expect = 10.0 - 2.0 * std::f64::consts::TAU;
    assert!((g.as_const(wrapped).unwrap() - expect).abs() < 1e-15);
}

#[test]
fn parameters_are_never_folded() {
    let mut g = Graph::new();
    let k = g.symbol("K", SymbolKind::Parameter, Some(3.0)).unwrap();
    let kn = g.sym(k);
    let two = g.constant(2.0);
    let p = g.mul(kn, two);
    assert_eq!(g.as_const(p), None);
}

#[test]
fn symbol_kind_clash_is_an_error() {
    let mut g = Graph::new();
    let a = g.symbol("q", SymbolKind::Joint, None).unwrap();
    assert_eq!(g.symbol("q", SymbolKind::Joint, None).unwrap(), a);
    let e = g.symbol("q", SymbolKind::Input, None).unwrap_err();
    assert!(e.to_string().contains("`q`"));
    assert!(g.symbol("t", SymbolKind::Virtual, None).is_err());
}

#[test]
fn angle_diff_wraps_into_half_open_interval() {
    use node::wrap_angle;
    use std::f64::consts::PI;
    assert_eq!(wrap_angle(0.25), 0.25);
    assert_eq!(wrap_angle(PI), -PI);
    assert!((wrap_angle(3.0 * PI + 0.5) - (-PI + 0.5)).abs() < 1e-12);
    assert!((wrap_angle(-PI - 0.5) - (PI - 0.5)).abs() < 1e-12);
    for k in -20..20 {
        let w = wrap_angle(0.3 + k as f64 * 2.0 * PI);
        assert!((w - 0.3).abs() < 1e-12, "k={k}: {w}");
    }
}
