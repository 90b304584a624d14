//! The plant's resend timeout, derived from the RTTs it measures as TCP derives its
//! retransmission timeout (RFC 6298): a smoothed RTT `srtt` and a mean deviation `rttvar`,
//! and `RTO = max(srtt + 4 rttvar, 1.25 srtt)` clamped to `[rto_min, rto_max]`. Before
//! the first RTT the timeout is `rto_initial`. The 1.25 `srtt` floor keeps a steady RTT
//! (`rttvar` decaying towards 0) from resending samples that are merely on their way.
//! The resend rule itself is in docs/PROTOCOL.md and the session ([`super::PlantSession`]).

/// Smoothed RTT estimate and the resend timeout it implies (seconds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RttEstimator {
    initial: f64,
    min: f64,
    max: f64,
    /// `(srtt, rttvar)` once an RTT was measured.
    smoothed: Option<(f64, f64)>,
}

impl RttEstimator {
    /// An estimator with no RTT yet: [`RttEstimator::rto`] is `initial` until the first
    /// [`RttEstimator::update`], then clamped to `[min, max]` (which needs `min <= max`).
    pub fn new(initial: f64, min: f64, max: f64) -> Self {
        Self {
            initial,
            min,
            max,
            smoothed: None,
        }
    }

    /// Take one measured RTT (s): the first sets `srtt = rtt`, `rttvar = rtt / 2`; each
    /// later one `rttvar = 3/4 rttvar + 1/4 |srtt - rtt|`, then `srtt = 7/8 srtt + 1/8 rtt`.
    pub fn update(&mut self, rtt: f64) {
        self.smoothed = Some(match self.smoothed {
            None => (rtt, rtt / 2.0),
            Some((srtt, rttvar)) => {
                let rttvar = 0.75 * rttvar + 0.25 * (srtt - rtt).abs();
                (0.875 * srtt + 0.125 * rtt, rttvar)
            }
        });
    }

    /// The smoothed RTT (s), once one was measured.
    pub fn srtt(&self) -> Option<f64> {
        self.smoothed.map(|(srtt, _)| srtt)
    }

    /// The RTT's mean deviation (s), once one was measured.
    pub fn rttvar(&self) -> Option<f64> {
        self.smoothed.map(|(_, rttvar)| rttvar)
    }

    /// The resend timeout in force (s).
    pub fn rto(&self) -> f64 {
        match self.smoothed {
            None => self.initial,
            Some((srtt, rttvar)) => (srtt + 4.0 * rttvar)
                .max(1.25 * srtt)
                .clamp(self.min, self.max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant_default() -> RttEstimator {
        RttEstimator::new(1.0, 0.05, 1.0)
    }

    #[test]
    fn before_any_rtt_the_timeout_is_the_initial_one() {
        let e = plant_default();
        assert_eq!(e.rto(), 1.0);
        assert_eq!((e.srtt(), e.rttvar()), (None, None));
        // Not clamped: the initial timeout may lie outside the RTT-derived bounds.
        assert_eq!(RttEstimator::new(3.0, 0.05, 1.0).rto(), 3.0);
    }

    #[test]
    fn the_first_rtt_sets_srtt_and_half_of_it_as_deviation() {
        let mut e = plant_default();
        e.update(0.2);
        assert_eq!((e.srtt(), e.rttvar()), (Some(0.2), Some(0.1)));
        // 0.2 + 4 * 0.1
        assert!((e.rto() - 0.6).abs() < 1e-15, "{}", e.rto());
    }

    #[test]
    fn later_rtts_follow_rfc_6298() {
        let mut e = plant_default();
        e.update(0.2);
        e.update(0.3);
        // rttvar = 0.75 * 0.1 + 0.25 * |0.2 - 0.3|, srtt = 0.875 * 0.2 + 0.125 * 0.3
        let srtt = 0.875 * 0.2 + 0.125 * 0.3;
        let rttvar = 0.75 * 0.1 + 0.25 * (0.2f64 - 0.3).abs();
        assert_eq!(e.srtt(), Some(srtt));
        assert_eq!(e.rttvar(), Some(rttvar));
        assert_eq!(e.rto(), srtt + 4.0 * rttvar);
    }

    #[test]
    fn a_steady_rtt_keeps_the_timeout_at_least_a_quarter_above_it() {
        let mut e = plant_default();
        for _ in 0..200 {
            e.update(0.24);
        }
        assert!(e.rttvar().unwrap() < 1e-6);
        assert!((e.rto() - 1.25 * 0.24).abs() < 1e-12, "{}", e.rto());
    }

    #[test]
    fn the_timeout_is_clamped_to_its_bounds() {
        let mut short = plant_default();
        short.update(0.01);
        assert_eq!(short.rto(), 0.05, "rto_min");
        let mut long = plant_default();
        long.update(0.8);
        assert_eq!(long.rto(), 1.0, "rto_max");
    }
}
