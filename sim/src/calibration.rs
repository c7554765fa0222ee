//! The simulated robot's factory calibration: the kinematics info its
//! secondary interface publishes, and the DH rows its arm moves by.
//!
//! A real UR arm is measured at the factory; its controller reports the
//! nominal DH model plus the measured deltas (the kinematics-info
//! sub-package) and computes `actual_TCP_pose` with them, and a controller
//! that uses the nominal model puts the TCP millimetres (up to
//! centimetres) from where it is. The simulator reproduces this:
//! [`perturbed`] draws deltas from a seed, the arm's physics use the
//! perturbed rows (`CellConfig::kinematics`) and the secondary port
//! publishes them.
//!
//! Deltas of [`perturbed`]: each of the 24 DH values gets an independent
//! normal draw with standard deviation [`SIGMA_LENGTH`] (a, d) or
//! [`SIGMA_ANGLE`] (theta, alpha), clipped at 3 sigma. On the UR10 (reach
//! 1.3 m) a 1 mrad joint offset alone moves the TCP by up to about
//! 1.3 mm; the draws typically move it by a few millimetres.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use tfa_codegen::urdf::DhParams;
use tfa_runtime::ur::KinematicsInfo;

/// Standard deviation of the a and d deltas, m.
pub const SIGMA_LENGTH: f64 = 1.0e-3;
/// Standard deviation of the theta and alpha deltas, rad.
pub const SIGMA_ANGLE: f64 = 1.0e-3;

/// The nominal UR10 as the simulator publishes it by default (checksums
/// 0, status 0: no factory calibration).
pub fn nominal() -> KinematicsInfo {
    KinematicsInfo::UR10_NOMINAL
}

/// The nominal UR10 with deltas drawn from `seed` (see the module
/// documentation); the checksums are drawn from the same seed, the
/// calibration status is 1.
pub fn perturbed(seed: u64) -> KinematicsInfo {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6361_6c69_6272_6174);
    let mut draw = |sigma: f64| match Normal::new(0.0, sigma) {
        Ok(n) => {
            let x: f64 = n.sample(&mut rng);
            x.clamp(-3.0 * sigma, 3.0 * sigma)
        }
        Err(_) => 0.0,
    };
    let mut k = KinematicsInfo::UR10_NOMINAL;
    for j in 0..6 {
        k.theta[j] += draw(SIGMA_ANGLE);
        k.a[j] += draw(SIGMA_LENGTH);
        k.d[j] += draw(SIGMA_LENGTH);
        k.alpha[j] += draw(SIGMA_ANGLE);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for c in &mut k.checksums {
        *c = rand::Rng::random(&mut rng);
    }
    k.calibration_status = 1;
    k
}

/// The DH rows of a kinematics info.
pub fn dh_of(k: &KinematicsInfo) -> DhParams {
    DhParams {
        theta: k.theta,
        a: k.a,
        d: k.d,
        alpha: k.alpha,
    }
}
