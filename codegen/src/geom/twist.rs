//! Known motions of frames: a frame's derivative with respect to a symbol
//! as a spatial twist, recorded with the frame and carried through
//! compositions and inverses.
//!
//! A frame `F = (R, p)` moves with a symbol `s` by the twist `(w, v)`
//! (both expressed in `F`'s base) when `dR/ds = [w]x R` and
//! `dp/ds = w x p + v`: a revolute joint with axis `z` through `o` is
//! `(z, o x z)`, a prismatic one along `z` is `(0, z)`. Kinematics records
//! the twists of every link pose it builds ([`Kinematics::frame`]);
//! [`Frame::compose`] and [`Frame::inverse`] derive the result's twists
//! from their operands' (`F = A B` moves by `V_A + Ad_A V_B`, `A^-1` by
//! `-Ad_(A^-1) V_A`). Each recorded twist also records the derivatives of
//! the frame's entries in the graph (see `Graph::seed_derivative`), so a
//! row built on a tool or task frame is differentiated from that frame's
//! entries up: a cross product per entry and joint, instead of the
//! derivatives of every composition below it.
//!
//! [`Kinematics::frame`]: crate::kinematics::Kinematics::frame

use super::{Frame, Vector3};
use crate::expr::{Graph, Id, SymId};

/// The motion of a frame with one symbol: `dR/ds = [w]x R`,
/// `dp/ds = w x p + v`, in the frame's base.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Twist {
    /// The symbol the frame moves with.
    pub sym: SymId,
    /// Angular velocity per unit of the symbol.
    pub w: Vector3,
    /// Linear velocity of the point at the base's origin per unit of the
    /// symbol.
    pub v: Vector3,
}

/// The twelve entries of `f`: position, then the rotation row-major.
pub(crate) fn entries(f: &Frame) -> [Id; 12] {
    let [p0, p1, p2] = f.pos.0;
    let r = f.rot.0;
    [
        p0, p1, p2, r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    ]
}

/// Records that `f` moves by `twists` (one per symbol) and the derivatives
/// of its entries that follow; an entry that does not depend on a twist's
/// symbol keeps its structural zero. A symbol whose twist is already known
/// for `f` keeps it (it is the same motion).
pub(crate) fn record(g: &mut Graph, f: &Frame, twists: Vec<Twist>) {
    let key = entries(f);
    let known = g.frame_twists.get(&key).cloned().unwrap_or_default();
    let twists: Vec<Twist> = twists
        .into_iter()
        .filter(|t| !known.iter().any(|k| k.sym == t.sym))
        .collect();
    if twists.is_empty() {
        return;
    }
    let depends: Vec<Vec<SymId>> = key.iter().map(|&e| g.symbols_of(&[e])).collect();
    for t in &twists {
        if !depends.iter().any(|d| d.contains(&t.sym)) {
            continue;
        }
        let wp = t.w.cross(g, &f.pos);
        let dp = wp.add(g, &t.v);
        let dcols: [Vector3; 3] = std::array::from_fn(|c| f.rot.col(c));
        let dcols = dcols.map(|c| t.w.cross(g, &c));
        let mut d = dp.0.to_vec();
        for row in 0..3 {
            for dc in &dcols {
                d.push(dc.0[row]);
            }
        }
        for ((&e, &de), on) in key.iter().zip(&d).zip(&depends) {
            if on.contains(&t.sym) {
                g.seed_derivative(e, t.sym, de);
            }
        }
    }
    g.frame_twists.entry(key).or_default().extend(twists);
}

/// The twist with `s` of a frame that moves by `known` and depends on
/// `deps`: recorded, zero if it does not depend on `s`, `None` if unknown.
fn twist_of(g: &mut Graph, known: &[Twist], deps: &[SymId], s: SymId) -> Option<Twist> {
    if let Some(t) = known.iter().find(|t| t.sym == s) {
        return Some(*t);
    }
    if deps.contains(&s) {
        return None;
    }
    let zero = Vector3::zero(g);
    Some(Twist {
        sym: s,
        w: zero,
        v: zero,
    })
}

/// Records the twists of `f = a b` from those of `a` and `b`:
/// `w = w_a + R_a w_b`, `v = v_a + R_a v_b + p_a x (R_a w_b)`, for every
/// symbol where both operands' motions are known (recorded, or none).
pub(crate) fn compose(g: &mut Graph, a: &Frame, b: &Frame, f: &Frame) {
    let ta = g.frame_twists.get(&entries(a)).cloned().unwrap_or_default();
    let tb = g.frame_twists.get(&entries(b)).cloned().unwrap_or_default();
    if ta.is_empty() && tb.is_empty() {
        return;
    }
    let mut syms: Vec<SymId> = ta.iter().chain(&tb).map(|t| t.sym).collect();
    syms.sort_unstable();
    syms.dedup();
    let (da, db) = (g.symbols_of(&entries(a)), g.symbols_of(&entries(b)));
    let mut out = Vec::with_capacity(syms.len());
    for s in syms {
        let (Some(x), Some(y)) = (twist_of(g, &ta, &da, s), twist_of(g, &tb, &db, s)) else {
            continue;
        };
        let rw = a.rot.apply(g, &y.w);
        let rv = a.rot.apply(g, &y.v);
        let prw = a.pos.cross(g, &rw);
        let w = x.w.add(g, &rw);
        let v = x.v.add(g, &rv);
        let v = v.add(g, &prw);
        out.push(Twist { sym: s, w, v });
    }
    record(g, f, out);
}

/// Records the twists of `f = a^-1` from those of `a`:
/// `w = -R_a^T w_a`, `v = -R_a^T (v_a + w_a x p_a)`.
pub(crate) fn inverse(g: &mut Graph, a: &Frame, f: &Frame) {
    let Some(ta) = g.frame_twists.get(&entries(a)).cloned() else {
        return;
    };
    let rt = a.rot.transpose();
    let out = ta
        .iter()
        .map(|t| {
            let w = rt.apply(g, &t.w).neg(g);
            let wp = t.w.cross(g, &a.pos);
            let vw = t.v.add(g, &wp);
            let v = rt.apply(g, &vw).neg(g);
            Twist { sym: t.sym, w, v }
        })
        .collect();
    record(g, f, out);
}
