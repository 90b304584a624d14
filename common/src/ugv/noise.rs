//! Camera measurement noise (Chapter II): uniform, pixel-quantisation-like errors on the
//! measured pose.

use super::{CameraNoise, DiffDrive};
use proto::geom::Pose;
use rand::Rng;

impl CameraNoise {
    /// The dissertation's values: 0.008 m and 3 degrees.
    pub fn ispace(seed: u64) -> Self {
        Self::new(0.008, 3f64.to_radians(), seed)
    }

    pub fn new(pos: f64, heading: f64, seed: u64) -> Self {
        use rand::SeedableRng;
        Self {
            pos,
            heading,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// A noisy measurement of `pose`: independent uniform errors in `[-pos, pos]` on x and y
    /// and `[-heading, heading]` on phi (phi is not wrapped). Draws three numbers per call,
    /// so the sequence depends only on the seed and the number of calls. Negative bounds
    /// act as their absolute value; NaN bounds give NaN errors (never a panic).
    pub fn measure(&mut self, pose: Pose) -> Pose {
        let mut u = |a: f64| a.abs() * (2.0 * self.rng.gen::<f64>() - 1.0);
        let dx = u(self.pos);
        let dy = u(self.pos);
        let dphi = u(self.heading);
        Pose {
            x: pose.x + dx,
            y: pose.y + dy,
            phi: pose.phi + dphi,
        }
    }
}

/// Wheel-encoder error of a simulated robot's odometry: each wheel's increment is off by
/// a relative error drawn uniformly in `[-slip, slip]` per integration step, and the
/// error of the pose it integrates to grows as dead reckoning's does. The odometry is the
/// true pose plus [`OdometryDrift::error`].
#[derive(Debug, Clone)]
pub struct OdometryDrift {
    pub slip: f64,
    error: Pose,
    wheels: Option<(f64, f64)>,
    rng: rand_chacha::ChaCha8Rng,
}

impl OdometryDrift {
    /// 1 % slip per wheel increment.
    pub fn encoders(seed: u64) -> Self {
        use rand::SeedableRng;
        Self {
            slip: 0.01,
            error: Pose::default(),
            wheels: None,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x0D0_E7E1),
        }
    }

    /// The wheels have turned to `th_r`, `th_l` (rad) with the robot at heading `phi`:
    /// add the error of this increment (the wheels' radius and half track: `drive`).
    pub fn handle_wheels(&mut self, th_r: f64, th_l: f64, phi: f64, drive: DiffDrive) {
        let (r, b1) = (drive.r(), drive.b1());
        let Some((r0, l0)) = self.wheels.replace((th_r, th_l)) else {
            return;
        };
        let mut e = |d: f64| d * self.slip * (2.0 * self.rng.gen::<f64>() - 1.0);
        let (er, el) = (r * e(th_r - r0), r * e(th_l - l0));
        let ds = (er + el) / 2.0;
        self.error.phi += (er - el) / (2.0 * b1);
        let heading = phi + self.error.phi;
        self.error.x += ds * heading.cos();
        self.error.y += ds * heading.sin();
    }

    /// The accumulated error (m, m, rad).
    pub fn error(&self) -> Pose {
        self.error
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn odometry_drifts_with_the_distance_driven_and_not_at_rest() {
        let mut d = OdometryDrift::encoders(3);
        for _ in 0..100 {
            d.handle_wheels(0.0, 0.0, 0.0, DiffDrive::new(0.036, 0.0865));
        }
        assert_eq!(d.error(), Pose::default(), "no motion, no error");
        // 100 wheel radians (3.6 m) in 1,000 increments: an error of millimetres, not zero.
        for k in 1..=1000 {
            let th = k as f64 * 0.1;
            d.handle_wheels(th, th, 0.0, DiffDrive::new(0.036, 0.0865));
        }
        let e = d.error();
        let pos = e.x.hypot(e.y);
        assert!(pos > 1e-5 && pos < 0.036, "{e:?}");
        let mut again = OdometryDrift::encoders(3);
        for _ in 0..100 {
            again.handle_wheels(0.0, 0.0, 0.0, DiffDrive::new(0.036, 0.0865));
        }
        for k in 1..=1000 {
            let th = k as f64 * 0.1;
            again.handle_wheels(th, th, 0.0, DiffDrive::new(0.036, 0.0865));
        }
        assert_eq!(again.error(), e, "deterministic for a seed");
    }

    #[test]
    fn deterministic_for_a_seed() {
        let p = Pose::new(1.0, -2.0, 0.5);
        let mut a = CameraNoise::ispace(7);
        let mut b = CameraNoise::ispace(7);
        let mut c = CameraNoise::ispace(8);
        let sa: Vec<Pose> = (0..50).map(|_| a.measure(p)).collect();
        let sb: Vec<Pose> = (0..50).map(|_| b.measure(p)).collect();
        let sc: Vec<Pose> = (0..50).map(|_| c.measure(p)).collect();
        assert_eq!(sa, sb);
        assert_ne!(sa, sc);
    }

    #[test]
    fn bounded_uniform_and_centred() {
        let p = Pose::new(0.3, 0.4, -1.0);
        let mut n = CameraNoise::ispace(42);
        let h = 3f64.to_radians();
        let (mut max_x, mut max_phi, mut sum_y, mut sq_x) = (0.0f64, 0.0f64, 0.0, 0.0);
        let count = 20_000;
        for _ in 0..count {
            let m = n.measure(p);
            let (dx, dy, dphi) = (m.x - p.x, m.y - p.y, m.phi - p.phi);
            assert!(dx.abs() <= 0.008 + 1e-15 && dy.abs() <= 0.008 + 1e-15);
            assert!(dphi.abs() <= h + 1e-15);
            max_x = max_x.max(dx.abs());
            max_phi = max_phi.max(dphi.abs());
            sum_y += dy;
            sq_x += dx * dx;
        }
        // fills the interval, zero mean, variance of a uniform law a^2/3
        assert!(max_x > 0.0079 && max_phi > 0.99 * h);
        assert!((sum_y / count as f64).abs() < 2e-4);
        let var = sq_x / count as f64;
        assert!(
            (var / (0.008f64.powi(2) / 3.0) - 1.0).abs() < 0.05,
            "var {var}"
        );
    }

    #[test]
    fn zero_and_odd_bounds_do_not_panic() {
        let p = Pose::new(1.0, 2.0, 3.0);
        assert_eq!(CameraNoise::new(0.0, 0.0, 1).measure(p), p);
        let m = CameraNoise::new(-0.01, -0.1, 1).measure(p);
        assert!((m.x - p.x).abs() <= 0.01);
        assert!(CameraNoise::new(f64::NAN, 0.0, 1).measure(p).x.is_nan());
    }
}
