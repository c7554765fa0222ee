//! A frictionless roller of radius `r` pressed against a [`Contour`], and
//! the [`Placement`] of the contour plane in the world.
//!
//! The contact is a linear spring along the contour normal: with the
//! roller centre at signed distance `d` from the contour (`> 0` outside the
//! workpiece), the penetration is `δ = r − d` and, when `δ > 0`, the contour
//! pushes the roller with
//!
//! `f = K(θ) · δ · n`,
//!
//! where `n` is the unit outward contour normal at the point of the contour
//! closest to the roller centre and `θ = atan2(n_y, n_x)` its direction in
//! the contour plane frame. **Sign convention:** [`Contact::force`] is the
//! force the contour exerts *on the roller*, in the contour plane frame, in
//! newtons; it points along `+n` (away from the workpiece). Without
//! friction there is no tangential component and no moment about the
//! roller centre.
//!
//! `K(θ)` is the true contact stiffness, optionally varying with the normal
//! direction ([`StiffnessVariation`]), which models the directional
//! stiffness variation the paper blames for the sinusoidal force error of
//! experiment 1, scenario 2.

use std::f64::consts::PI;

use nalgebra::Vector3;
use thiserror::Error;

use super::contour::{Closest, Contour};

/// Default true contact stiffness, N/m (the paper's modelled stiffness).
pub const DEFAULT_STIFFNESS: f64 = 2500.0;

/// Default roller radius, m.
pub const DEFAULT_ROLLER_RADIUS: f64 = 0.0125;

/// Directional variation of the contact stiffness:
/// `K(θ) = K0 (1 + amplitude · cos(harmonic · (θ − phase)))`, with `θ` the
/// direction angle (rad) of the outward contour normal at the contact point,
/// in the contour plane frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StiffnessVariation {
    /// Relative amplitude, in `[0, 1)` (so `K(θ) > 0`).
    pub amplitude: f64,
    /// Harmonic number (`1` = once per revolution of the normal).
    pub harmonic: u32,
    /// Phase, rad: the normal direction of maximum stiffness (for
    /// `harmonic = 1`).
    pub phase: f64,
}

impl StiffnessVariation {
    /// Checks `amplitude ∈ [0, 1)` and a finite phase.
    pub fn validate(&self) -> Result<(), ContactError> {
        if !(self.amplitude >= 0.0 && self.amplitude < 1.0) {
            return Err(ContactError::Amplitude(self.amplitude));
        }
        if !self.phase.is_finite() {
            return Err(ContactError::Phase(self.phase));
        }
        Ok(())
    }

    /// The factor `1 + amplitude · cos(harmonic · (θ − phase))`.
    pub fn factor(&self, theta: f64) -> f64 {
        1.0 + self.amplitude * (f64::from(self.harmonic) * (theta - self.phase)).cos()
    }
}

/// Why a [`ContactModel`] or [`Placement`] was rejected.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum ContactError {
    /// Non-positive or non-finite stiffness.
    #[error("contact stiffness {0} N/m must be positive and finite")]
    Stiffness(f64),
    /// Non-positive or non-finite roller radius.
    #[error("roller radius {0} m must be positive and finite")]
    RollerRadius(f64),
    /// Stiffness-variation amplitude outside `[0, 1)`.
    #[error("stiffness variation amplitude {0} must be in [0, 1) so the stiffness stays positive")]
    Amplitude(f64),
    /// Non-finite stiffness-variation phase.
    #[error("stiffness variation phase {0} rad must be finite")]
    Phase(f64),
    /// Non-finite placement origin or yaw.
    #[error("contour placement origin ({x}, {y}, {z}) m / yaw {yaw} rad must be finite")]
    Placement {
        /// Origin x, m.
        x: f64,
        /// Origin y, m.
        y: f64,
        /// Origin z, m.
        z: f64,
        /// Yaw, rad.
        yaw: f64,
    },
}

/// The contact between a frictionless roller and a contour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactModel {
    /// The true nominal contact stiffness `K0`, N/m (default
    /// [`DEFAULT_STIFFNESS`]).
    pub stiffness: f64,
    /// Roller radius `r`, m (default [`DEFAULT_ROLLER_RADIUS`]).
    pub roller_radius: f64,
    /// Optional directional stiffness variation (default `None`: constant).
    pub variation: Option<StiffnessVariation>,
}

impl Default for ContactModel {
    fn default() -> Self {
        Self {
            stiffness: DEFAULT_STIFFNESS,
            roller_radius: DEFAULT_ROLLER_RADIUS,
            variation: None,
        }
    }
}

/// The result of one contact evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Force the contour exerts on the roller, N, in the contour plane
    /// frame; along `+closest.outward_normal`; zero out of contact.
    pub force: [f64; 2],
    /// Penetration `r − signed distance of the roller centre`, m, clamped
    /// to `>= 0`.
    pub penetration: f64,
    /// Whether the penetration is positive.
    pub in_contact: bool,
    /// The closest contour point to the roller centre.
    pub closest: Closest,
    /// Local stiffness `K(θ)` at the closest point's normal direction, N/m
    /// (reported also out of contact).
    pub stiffness: f64,
}

impl ContactModel {
    /// Checks a positive finite stiffness and roller radius and a valid
    /// variation.
    pub fn validate(&self) -> Result<(), ContactError> {
        if !(self.stiffness.is_finite() && self.stiffness > 0.0) {
            return Err(ContactError::Stiffness(self.stiffness));
        }
        if !(self.roller_radius.is_finite() && self.roller_radius > 0.0) {
            return Err(ContactError::RollerRadius(self.roller_radius));
        }
        if let Some(v) = &self.variation {
            v.validate()?;
        }
        Ok(())
    }

    /// Local stiffness `K(θ)`, N/m, for an outward normal pointing at angle
    /// `theta` (rad, contour plane frame).
    pub fn local_stiffness(&self, theta: f64) -> f64 {
        match &self.variation {
            None => self.stiffness,
            Some(v) => self.stiffness * v.factor(theta),
        }
    }

    /// Evaluates the contact for the roller centre at `roller_centre` (m,
    /// contour plane frame). Assumes [`ContactModel::validate`] passed;
    /// allocation-free; a non-finite centre gives no contact (zero force)
    /// and NaN geometry, never a panic.
    pub fn contact(&self, contour: &Contour, roller_centre: [f64; 2]) -> Contact {
        let closest = contour.closest(roller_centre);
        let n = closest.outward_normal;
        let stiffness = self.local_stiffness(n[1].atan2(n[0]));
        let depth = self.roller_radius - closest.signed_distance;
        if depth > 0.0 {
            let f = stiffness * depth;
            Contact {
                force: [f * n[0], f * n[1]],
                penetration: depth,
                in_contact: true,
                closest,
                stiffness,
            }
        } else {
            Contact {
                force: [0.0, 0.0],
                penetration: 0.0,
                in_contact: false,
                closest,
                stiffness,
            }
        }
    }
}

/// How far a roller that rolls without slipping over a [`Contour`] has
/// turned: the angle (rad, counter-clockwise about the plane normal,
/// unwrapped) of a line fixed in the roller, relative to the plane's `x`
/// axis.
///
/// **Kinematics.** Without slip, the length of the roller's rim that passes
/// over the contact equals the contour's arc length `ds` it passes over,
/// so the rim turns by `ds / r` *relative to the contact normal*; the
/// normal itself turns by `dθ_n = κ ds` (signed curvature `κ`: `+1/R` on a
/// convex arc, `−1/R` on a concave one, `0` on a line). Relative to the
/// plane the roller therefore turns by
///
/// `dφ = ds / r + dθ_n`, i.e. `φ' = ṡ (1/r + κ)`:
///
/// `s / r` along a line, `s (1/r + 1/R)` around a convex arc (a coin
/// rolled once around an equal coin, `R = r`, makes two turns: the
/// coin-rotation paradox) and `s (1/r − 1/R)` inside a concave one.
/// Anything fixed in the roller (such as an eccentric axle's offset) makes
/// an angle with the contact normal that changes at `ṡ / r` alone.
/// Because `dθ_n` is taken from the contact normal itself (wrapped to
/// `(−π, π]`), the rule holds across segment joints and with the roller
/// centre anywhere off its nominal path (penetration, eccentricity).
///
/// Out of contact the roller keeps its angle relative to the tool (its
/// bearing holds it): `φ` follows the tool's yaw.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Rolling {
    angle: f64,
    last: Option<RollingSample>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct RollingSample {
    s: f64,
    normal_angle: f64,
    tool_yaw: f64,
}

/// `a` wrapped into `(−half, half]` of a period `2 half`.
fn wrap_half(a: f64, half: f64) -> f64 {
    let period = 2.0 * half;
    let w = a - period * (a / period).round();
    if w <= -half { w + period } else { w }
}

impl Rolling {
    /// A roller at angle `angle` (rad) that has not been advanced yet.
    pub fn new(angle: f64) -> Self {
        Self { angle, last: None }
    }

    /// The roller's angle relative to the plane's `x` axis, rad, unwrapped.
    pub fn angle(&self) -> f64 {
        self.angle
    }

    /// Advances the angle to a new contact evaluation: by `ds / r + dθ_n`
    /// since the previous call if `contact` is in contact, else by the
    /// change of `tool_yaw` (rad, the tool's heading in the plane). `ds` is
    /// the change of the closest point's arc length, wrapped to half the
    /// contour's `length` (m); `roller_radius` in m. The first call only
    /// records the sample. Non-finite geometry leaves the angle unchanged.
    pub fn advance(&mut self, contact: &Contact, length: f64, roller_radius: f64, tool_yaw: f64) {
        let n = contact.closest.outward_normal;
        let now = RollingSample {
            s: contact.closest.s,
            normal_angle: n[1].atan2(n[0]),
            tool_yaw,
        };
        if let Some(last) = self.last {
            let step = if contact.in_contact {
                let ds = wrap_half(now.s - last.s, 0.5 * length);
                let dn = wrap_half(now.normal_angle - last.normal_angle, PI);
                ds / roller_radius + dn
            } else {
                wrap_half(now.tool_yaw - last.tool_yaw, PI)
            };
            if step.is_finite() {
                self.angle += step;
            }
        }
        self.last = Some(now);
    }
}

/// Where the contour plane frame sits in the world: its origin, and a
/// rotation `yaw` about the world `z` axis. The plane is horizontal, at
/// height `origin.z`; plane `x, y` map to world `x, y` rotated by `yaw`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// Origin of the contour plane frame in the world, m.
    pub origin: Vector3<f64>,
    /// Rotation of the plane frame about world `z`, rad.
    pub yaw: f64,
}

impl Default for Placement {
    fn default() -> Self {
        Self {
            origin: Vector3::zeros(),
            yaw: 0.0,
        }
    }
}

impl Placement {
    /// Checks a finite origin and yaw.
    pub fn validate(&self) -> Result<(), ContactError> {
        let o = &self.origin;
        if o.iter().all(|v| v.is_finite()) && self.yaw.is_finite() {
            Ok(())
        } else {
            Err(ContactError::Placement {
                x: o.x,
                y: o.y,
                z: o.z,
                yaw: self.yaw,
            })
        }
    }

    /// A world point (m) in the plane frame: its `(x, y)` in the plane and
    /// its height above the plane (`z − origin.z`).
    pub fn to_plane(&self, p_world: &Vector3<f64>) -> ([f64; 2], f64) {
        let d = p_world - self.origin;
        (self.vector_to_plane(&d), d.z)
    }

    /// The horizontal part of a world vector, in the plane frame.
    pub fn vector_to_plane(&self, v_world: &Vector3<f64>) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [
            c * v_world.x + s * v_world.y,
            -s * v_world.x + c * v_world.y,
        ]
    }

    /// A plane-frame vector as a (horizontal) world vector.
    pub fn vector_to_world(&self, v: [f64; 2]) -> Vector3<f64> {
        let (s, c) = self.yaw.sin_cos();
        Vector3::new(c * v[0] - s * v[1], s * v[0] + c * v[1], 0.0)
    }

    /// A plane-frame point (on the plane) as a world point.
    pub fn point_to_world(&self, p: [f64; 2]) -> Vector3<f64> {
        self.origin + self.vector_to_world(p)
    }

    /// A direction angle in the plane frame (rad) as a world yaw angle.
    pub fn angle_to_world(&self, theta: f64) -> f64 {
        theta + self.yaw
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::plant::contour::Step;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::{FRAC_PI_2, PI, TAU};

    fn close(a: [f64; 2], b: [f64; 2], tol: f64) -> bool {
        (a[0] - b[0]).hypot(a[1] - b[1]) <= tol
    }

    #[test]
    fn default_model_is_valid() {
        let m = ContactModel::default();
        assert_eq!(m.stiffness, 2500.0);
        assert_eq!(m.roller_radius, 0.0125);
        assert!(m.variation.is_none());
        m.validate().unwrap();
    }

    #[test]
    fn force_is_k_times_penetration_along_normal() {
        let r_c = 0.0525;
        let c = Contour::circle(r_c).unwrap();
        let m = ContactModel::default();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for _ in 0..2000 {
            let phi = rng.random_range(-PI..PI);
            let pen = rng.random_range(1e-5..5e-3);
            let rho = r_c + m.roller_radius - pen;
            let u = [phi.cos(), phi.sin()];
            let k = m.contact(&c, [rho * u[0], rho * u[1]]);
            assert!(k.in_contact);
            assert!((k.penetration - pen).abs() < 1e-14);
            let mag = k.force[0].hypot(k.force[1]);
            assert!((mag - 2500.0 * pen).abs() < 1e-10);
            assert!(close(k.force, [mag * u[0], mag * u[1]], 1e-10));
            assert_eq!(k.stiffness, 2500.0);
        }
        // 10 N at 4 mm penetration.
        let k = m.contact(&c, [r_c + m.roller_radius - 0.004, 0.0]);
        assert!(close(k.force, [10.0, 0.0], 1e-10));
    }

    #[test]
    fn no_force_out_of_contact() {
        let c = Contour::circle(0.0525).unwrap();
        let m = ContactModel::default();
        let k = m.contact(&c, [0.0, 0.0525 + 0.0125 + 1e-6]);
        assert!(!k.in_contact);
        assert_eq!(k.force, [0.0, 0.0]);
        assert_eq!(k.penetration, 0.0);
        // Exactly touching: no force.
        let k = m.contact(&c, [0.0, 0.0525 + 0.0125]);
        assert!(!k.in_contact && k.force == [0.0, 0.0]);
    }

    #[test]
    fn concave_contact_pushes_towards_arc_centre() {
        let c = Contour::complex();
        let m = ContactModel::default();
        let (idx, seg) = c
            .segments()
            .iter()
            .enumerate()
            .find(|(_, s)| s.curvature < 0.0)
            .unwrap();
        let centre = seg.centre().unwrap();
        let r_eff = c.effective_radius(idx, m.roller_radius).unwrap();
        // Roller centre straight below the dent centre, 2 mm too deep.
        let p = [centre[0], centre[1] - (r_eff + 0.002)];
        let k = m.contact(&c, p);
        assert_eq!(k.closest.segment, idx);
        assert!((k.penetration - 0.002).abs() < 1e-12);
        assert!(close(k.force, [0.0, 2500.0 * 0.002], 1e-9), "{:?}", k.force);
    }

    #[test]
    fn stiffness_variation_formula() {
        let v = StiffnessVariation {
            amplitude: 0.2,
            harmonic: 2,
            phase: 0.3,
        };
        let m = ContactModel {
            variation: Some(v),
            ..ContactModel::default()
        };
        m.validate().unwrap();
        let r_c = 0.0525;
        let c = Contour::circle(r_c).unwrap();
        let pen = 0.003;
        for i in 0..64 {
            let theta = -PI + f64::from(i) * (2.0 * PI / 64.0);
            let expect = 2500.0 * (1.0 + 0.2 * (2.0 * (theta - 0.3)).cos());
            assert!((m.local_stiffness(theta) - expect).abs() < 1e-9);
            let rho = r_c + m.roller_radius - pen;
            let k = m.contact(&c, [rho * theta.cos(), rho * theta.sin()]);
            assert!((k.stiffness - expect).abs() < 1e-9);
            let mag = k.force[0].hypot(k.force[1]);
            assert!((mag - expect * pen).abs() < 1e-9);
        }
        // Maximum at the phase, minimum half a period later.
        assert!((m.local_stiffness(0.3) - 3000.0).abs() < 1e-9);
        assert!((m.local_stiffness(0.3 + FRAC_PI_2) - 2000.0).abs() < 1e-9);
    }

    #[test]
    fn invalid_models_are_rejected() {
        let bad_amp = |a: f64| ContactModel {
            variation: Some(StiffnessVariation {
                amplitude: a,
                harmonic: 1,
                phase: 0.0,
            }),
            ..ContactModel::default()
        };
        assert_eq!(bad_amp(1.0).validate(), Err(ContactError::Amplitude(1.0)));
        assert_eq!(bad_amp(1.5).validate(), Err(ContactError::Amplitude(1.5)));
        assert_eq!(bad_amp(-0.1).validate(), Err(ContactError::Amplitude(-0.1)));
        assert!(bad_amp(f64::NAN).validate().is_err());
        assert!(bad_amp(0.0).validate().is_ok());
        let e = bad_amp(1.0).validate().unwrap_err();
        assert!(e.to_string().contains("[0, 1)"), "{e}");
        for k in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let m = ContactModel {
                stiffness: k,
                ..ContactModel::default()
            };
            assert!(matches!(m.validate(), Err(ContactError::Stiffness(_))));
        }
        for r in [0.0, -0.01, f64::NAN] {
            let m = ContactModel {
                roller_radius: r,
                ..ContactModel::default()
            };
            assert!(matches!(m.validate(), Err(ContactError::RollerRadius(_))));
        }
        let m = ContactModel {
            variation: Some(StiffnessVariation {
                amplitude: 0.1,
                harmonic: 1,
                phase: f64::INFINITY,
            }),
            ..ContactModel::default()
        };
        assert!(matches!(m.validate(), Err(ContactError::Phase(_))));
    }

    #[test]
    fn non_finite_centre_gives_no_force() {
        let c = Contour::complex();
        let m = ContactModel::default();
        let k = m.contact(&c, [f64::NAN, 0.0]);
        assert!(!k.in_contact);
        assert_eq!(k.force, [0.0, 0.0]);
    }

    /// Rolls a roller of radius `r` along the centre positions `centre(k)`,
    /// `k = 0..=steps`, returning the final angle (from 0) and the last
    /// contact (every position must be in contact).
    fn roll(
        contour: &Contour,
        r: f64,
        steps: usize,
        centre: impl Fn(usize) -> [f64; 2],
    ) -> (f64, Contact) {
        let m = ContactModel {
            roller_radius: r,
            ..ContactModel::default()
        };
        let mut rolling = Rolling::default();
        let mut last = None;
        for k in 0..=steps {
            let c = m.contact(contour, centre(k));
            assert!(c.in_contact, "step {k}: out of contact");
            rolling.advance(&c, contour.length(), r, 0.0);
            last = Some(c);
        }
        (rolling.angle(), last.unwrap())
    }

    /// 4 cm/s at 200 Hz: the roller centre advances about 0.2 mm a tick.
    const STEP: f64 = 0.0002;
    /// Penetration of the rolled roller, m (10 N at 2500 N/m).
    const PEN: f64 = 0.004;

    #[test]
    fn rolling_along_a_line_turns_by_s_over_r() {
        // A stadium: a 0.3 m bottom line heading +x, interior above.
        let (len, big) = (0.3, 0.05);
        let c = Contour::from_steps(
            [0.0, 0.0],
            0.0,
            &[
                Step::Line { length: len },
                Step::Arc {
                    radius: big,
                    angle: PI,
                },
                Step::Line { length: len },
                Step::Arc {
                    radius: big,
                    angle: PI,
                },
            ],
        )
        .unwrap();
        let r = 0.0125;
        let n = 1000; // 0.2 m
        let (angle, last) = roll(&c, r, n, |k| [0.01 + STEP * k as f64, -(r - PEN)]);
        let s = STEP * n as f64;
        assert!((last.closest.s - (0.01 + s)).abs() < 1e-12);
        // Counter-clockwise: the roller rolls on the underside of the line
        // while moving +x (a wheel under a ceiling).
        let expect = s / r;
        assert!((angle - expect).abs() < 1e-9, "{angle} vs {expect}");
    }

    #[test]
    fn rolling_outside_a_circle_turns_by_s_over_r_plus_s_over_big_r() {
        let r = 0.0125;
        for (big, revolutions) in [(0.0525, 1.5), (0.2, 0.3), (r, 1.0)] {
            let c = Contour::circle(big).unwrap();
            let rho = big + r - PEN;
            // About 0.2 mm of arc length per step on the contour.
            let total = revolutions * TAU;
            let n = (total * big / STEP).ceil() as usize;
            let (angle, _) = roll(&c, r, n, |k| {
                let a = FRAC_PI_2 + total * k as f64 / n as f64;
                [rho * a.cos(), rho * a.sin()]
            });
            let s = total * big;
            let expect = s * (1.0 / r + 1.0 / big);
            println!(
                "R = {big} m, {revolutions} rev: {angle:.12} rad, closed form {expect:.12} rad"
            );
            assert!(
                (angle - expect).abs() < 1e-9,
                "R = {big}: {angle} vs {expect}"
            );
            if big == r {
                // The coin-rotation paradox: a coin rolled once around an
                // equal coin makes two turns.
                assert!((angle - 2.0 * TAU).abs() < 1e-9, "{angle}");
            }
        }
    }

    #[test]
    fn rolling_inside_a_concave_arc_turns_by_s_over_r_minus_s_over_big_r() {
        let c = Contour::complex();
        let r = 0.0125;
        let (idx, seg) = c
            .segments()
            .iter()
            .enumerate()
            .find(|(_, s)| s.curvature < 0.0)
            .unwrap();
        let centre = seg.centre().unwrap();
        let big = seg.radius().unwrap();
        // The roller inside the dent's circle, its centre R - r + pen from
        // the arc's centre, over the middle 40° of the 60° arc.
        let rho = big - r + PEN;
        let (a0, a1) = (
            -FRAC_PI_2 - 20f64.to_radians(),
            -FRAC_PI_2 + 20f64.to_radians(),
        );
        let n = ((a1 - a0) * big / STEP).ceil() as usize;
        // CCW along the contour is clockwise about the dent's centre.
        let (angle, last) = roll(&c, r, n, |k| {
            let a = a1 - (a1 - a0) * k as f64 / n as f64;
            [centre[0] + rho * a.cos(), centre[1] + rho * a.sin()]
        });
        assert_eq!(last.closest.segment, idx);
        let s = (a1 - a0) * big;
        let expect = s * (1.0 / r - 1.0 / big);
        assert!((angle - expect).abs() < 1e-9, "{angle} vs {expect}");
    }

    #[test]
    fn one_lap_of_the_complex_contour_turns_by_length_over_r_plus_one_turn() {
        // Any closed contour: the normal turns once, so the roller turns by
        // L / r + 2 pi, whatever the segments.
        let c = Contour::complex();
        let r = 0.0125;
        let len = c.length();
        let n = (len / STEP).ceil() as usize;
        let (angle, _) = roll(&c, r, n, |k| {
            let p = c.point_at(len * k as f64 / n as f64);
            let d = r - PEN;
            [
                p.point[0] + d * p.outward_normal[0],
                p.point[1] + d * p.outward_normal[1],
            ]
        });
        let expect = len / r + TAU;
        assert!((angle - expect).abs() < 1e-9, "{angle} vs {expect}");
    }

    #[test]
    fn out_of_contact_the_roller_turns_with_the_tool() {
        let c = Contour::circle(0.0525).unwrap();
        let m = ContactModel::default();
        let away = m.contact(&c, [0.0, 0.2]);
        assert!(!away.in_contact);
        let mut rolling = Rolling::new(0.3);
        for k in 0..=100 {
            // The tool turns by 0.7 rad through +-pi.
            rolling.advance(
                &away,
                c.length(),
                m.roller_radius,
                PI - 0.2 + 0.007 * f64::from(k),
            );
        }
        assert!((rolling.angle() - 1.0).abs() < 1e-12, "{}", rolling.angle());
        // A NaN contact leaves the angle as it is.
        let nan = m.contact(&c, [f64::NAN, 0.0]);
        rolling.advance(&nan, c.length(), m.roller_radius, f64::NAN);
        assert!((rolling.angle() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn placement_round_trip() {
        let pl = Placement {
            origin: Vector3::new(0.5, -0.3, 0.2),
            yaw: 0.7,
        };
        pl.validate().unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..100 {
            let p = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let h = rng.random_range(-0.1..0.1);
            let w = pl.point_to_world(p) + Vector3::new(0.0, 0.0, h);
            let (q, hq) = pl.to_plane(&w);
            assert!(close(p, q, 1e-15) && (h - hq).abs() < 1e-15);
            let v = pl.vector_to_world(p);
            assert!((v.norm() - p[0].hypot(p[1])).abs() < 1e-15 && v.z == 0.0);
            assert!(close(pl.vector_to_plane(&v), p, 1e-15));
        }
        // Plane x axis is world direction yaw.
        let x = pl.vector_to_world([1.0, 0.0]);
        assert!((x.y.atan2(x.x) - pl.angle_to_world(0.0)).abs() < 1e-15);
        let bad = Placement {
            yaw: f64::NAN,
            ..Placement::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(ContactError::Placement { .. })
        ));
    }
}
