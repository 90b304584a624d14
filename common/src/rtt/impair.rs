//! [`Impairments`]: network faults beyond delay, applied per direction and seeded, shared by
//! the real proxy and the virtual-time simulator: random loss, bursty (Gilbert-Elliott)
//! loss, a rate limit with a bounded queue, FIFO order (no reordering under jitter),
//! duplication and corruption (bit flips).
//!
//! Sans-I/O: [`Impairments::apply`] takes the datagram's arrival time `now`, its direction,
//! its payload and a closure drawing its delay (called only for a datagram that was not
//! dropped, so a lost uplink does not consume an RTT sample), and returns the copies to
//! release, each with its absolute release time, or the [`DropReason`]. Pipeline, in order:
//!
//! 1. random loss with probability `loss` (reason `loss`);
//! 2. Gilbert-Elliott: the two-state chain steps once per datagram (good -> bad with
//!    probability `p`, bad -> good with `r`), then the datagram is lost with probability
//!    `h` in the bad state and `k` in the good state (reason `burst_loss`);
//! 3. rate limit: the datagram is serialised at `rate` bytes/s behind those already queued;
//!    if `queue` datagrams are still waiting to be serialised it is dropped (reason
//!    `rate_queue_full`); it leaves the bottleneck at `depart >= now`;
//! 4. delay: release at `depart + delay`; with reordering off (FIFO), never before the
//!    previous datagram of the same direction;
//! 5. duplication with probability `duplicate`: a second copy released at the same instant
//!    (after the first);
//! 6. corruption: each copy, with probability `corrupt`, gets one random bit flipped.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{Dir, DropReason, RttError};

/// Gilbert-Elliott bursty-loss parameters (all probabilities in `[0, 1]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gilbert {
    /// P(good -> bad) per datagram.
    pub p: f64,
    /// P(bad -> good) per datagram.
    pub r: f64,
    /// Loss probability in the bad state (default 1).
    #[serde(default = "one")]
    pub h: f64,
    /// Loss probability in the good state (default 0).
    #[serde(default)]
    pub k: f64,
}

fn one() -> f64 {
    1.0
}

impl Gilbert {
    /// Parse `p,r[,h,k]` (the CLI form of `--gilbert`).
    pub fn parse(s: &str) -> Result<Self, RttError> {
        let bad = |msg: &str| RttError::Spec {
            what: "gilbert model",
            input: s.to_string(),
            msg: msg.to_string(),
        };
        let v: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad("expected p,r[,h,k] as numbers"))?;
        let g = match v[..] {
            [p, r] => Gilbert {
                p,
                r,
                h: 1.0,
                k: 0.0,
            },
            [p, r, h] => Gilbert { p, r, h, k: 0.0 },
            [p, r, h, k] => Gilbert { p, r, h, k },
            _ => return Err(bad("expected 2 to 4 comma-separated values p,r[,h,k]")),
        };
        if ![g.p, g.r, g.h, g.k].iter().all(|x| (0.0..=1.0).contains(x)) {
            return Err(bad("every value must be a probability in [0, 1]"));
        }
        Ok(g)
    }

    /// Long-run loss rate: `pi_bad h + pi_good k`, `pi_bad = p / (p + r)`.
    pub fn mean_loss(&self) -> f64 {
        if self.p + self.r == 0.0 {
            return self.k;
        }
        let bad = self.p / (self.p + self.r);
        bad * self.h + (1.0 - bad) * self.k
    }
}

/// A rate limit: `bytes_per_s` with at most `queue` datagrams waiting.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateLimit {
    pub bytes_per_s: f64,
    pub queue: usize,
}

impl RateLimit {
    /// Most datagrams waiting to be serialised, unless set.
    pub const DEFAULT_QUEUE: usize = 64;
}

/// The impairments of one direction. The default impairs nothing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DirImpairments {
    /// Independent loss probability.
    pub loss: f64,
    pub gilbert: Option<Gilbert>,
    /// Probability that a datagram is delivered twice.
    pub duplicate: f64,
    /// Probability that a delivered copy has one bit flipped.
    pub corrupt: f64,
    /// True: each datagram is released at its own `arrival + delay`, so jitter may reorder;
    /// false (FIFO): never before the previous datagram of this direction.
    pub reorder: bool,
    pub rate: Option<RateLimit>,
}

impl Default for DirImpairments {
    fn default() -> Self {
        Self {
            loss: 0.0,
            gilbert: None,
            duplicate: 0.0,
            corrupt: 0.0,
            reorder: true,
            rate: None,
        }
    }
}

impl DirImpairments {
    /// True when nothing beyond delay is configured.
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }

    /// Check every probability and the rate.
    pub fn validate(&self) -> Result<(), String> {
        self.check()
            .map_err(|(setting, msg)| format!("--{setting} {msg}"))
    }

    /// [`DirImpairments::validate`] for direction `dir` of a scenario: the error names
    /// both flags that set the value and its scenario key ([`ImpairmentError`]).
    pub fn validate_in(&self, dir: Dir) -> Result<(), ImpairmentError> {
        self.check()
            .map_err(|(setting, msg)| ImpairmentError { dir, setting, msg })
    }

    /// The first bad value: its setting's flag name and what is wrong with it.
    fn check(&self) -> Result<(), (&'static str, String)> {
        for (name, v) in [
            ("loss", self.loss),
            ("duplicate", self.duplicate),
            ("corrupt", self.corrupt),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err((name, format!("{v} must be a probability in [0, 1]")));
            }
        }
        if let Some(r) = self.rate {
            if !(r.bytes_per_s.is_finite() && r.bytes_per_s > 0.0) {
                return Err(("rate", format!("{} must be positive", r.bytes_per_s)));
            }
            if r.queue == 0 {
                return Err(("rate-queue", "must be at least 1".into()));
            }
        }
        Ok(())
    }
}

/// A bad impairment value in one direction of a scenario: the setting (its flag's name
/// without the direction, as [`DirImpairments::validate`] names it) and what is wrong. Its
/// message names both flags that set the value and its scenario key, e.g. `--loss/--loss-down
/// (network.down.loss): 2 must be a probability in [0, 1]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{} (network.{dir}.{}): {msg}", self.flags(), self.key_in_direction())]
pub struct ImpairmentError {
    pub dir: Dir,
    pub setting: &'static str,
    pub msg: String,
}

impl ImpairmentError {
    /// The setting's key within its direction's section (`loss`, `rate.queue`, ...).
    pub fn key_in_direction(&self) -> &'static str {
        match self.setting {
            "rate" => "rate.bytes_per_s",
            "rate-queue" => "rate.queue",
            other => other,
        }
    }

    /// The scenario key (`network.down.loss`).
    pub fn key(&self) -> String {
        format!("network.{}.{}", self.dir, self.key_in_direction())
    }

    /// The flags that set the value: both directions' and this one's (the rate's queue has
    /// one flag for both).
    pub fn flags(&self) -> String {
        match self.setting {
            "rate-queue" => "--rate-queue".to_string(),
            s => format!("--{s}/--{s}-{}", self.dir),
        }
    }
}

/// Counters of one direction (drops are returned to the caller, who counts them by reason).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ImpairCounts {
    pub duplicated: u64,
    pub corrupted: u64,
    /// Datagrams held back by FIFO order (released later than their own arrival + delay).
    pub fifo_held: u64,
}

struct DirState {
    cfg: DirImpairments,
    rng: ChaCha8Rng,
    bad: bool,
    last_at: f64,
    /// Departure instants from the rate-limited bottleneck, of datagrams queued there.
    departures: VecDeque<f64>,
    busy_until: f64,
    counts: ImpairCounts,
}

impl DirState {
    fn new(cfg: DirImpairments, seed: u64) -> Self {
        Self {
            cfg,
            rng: ChaCha8Rng::seed_from_u64(seed),
            bad: false,
            last_at: f64::NEG_INFINITY,
            departures: VecDeque::new(),
            busy_until: f64::NEG_INFINITY,
            counts: ImpairCounts::default(),
        }
    }

    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && (p >= 1.0 || self.rng.gen::<f64>() < p)
    }

    fn lost(&mut self) -> Option<DropReason> {
        if self.chance(self.cfg.loss) {
            return Some(DropReason::Loss);
        }
        let g = self.cfg.gilbert?;
        let flip = if self.bad { g.r } else { g.p };
        if self.chance(flip) {
            self.bad = !self.bad;
        }
        let p = if self.bad { g.h } else { g.k };
        self.chance(p).then_some(DropReason::BurstLoss)
    }

    fn depart(&mut self, now: f64, len: usize) -> Result<f64, DropReason> {
        let Some(rate) = self.cfg.rate else {
            return Ok(now);
        };
        while self.departures.front().is_some_and(|&d| d <= now) {
            self.departures.pop_front();
        }
        if self.departures.len() >= rate.queue {
            return Err(DropReason::RateQueueFull);
        }
        let start = self.busy_until.max(now);
        let depart = start + len as f64 / rate.bytes_per_s;
        self.busy_until = depart;
        self.departures.push_back(depart);
        Ok(depart)
    }

    fn corrupt(&mut self, payload: &mut [u8]) {
        if !payload.is_empty() && self.chance(self.cfg.corrupt) {
            let bit = self.rng.gen_range(0..payload.len() * 8);
            payload[bit / 8] ^= 1 << (bit % 8);
            self.counts.corrupted += 1;
        }
    }
}

/// Seeded impairments of both directions; see the module docs for the pipeline.
pub struct Impairments {
    up: DirState,
    down: DirState,
}

impl Impairments {
    /// Impairments `up` and `down`, each direction with its own RNG stream from `seed`.
    pub fn new(up: DirImpairments, down: DirImpairments, seed: u64) -> Self {
        Self {
            up: DirState::new(
                up,
                seed ^ 0x5eed_0001_u64.wrapping_mul(0x9e37_79b9_7f4a_7c15),
            ),
            down: DirState::new(
                down,
                seed ^ 0x5eed_0002_u64.wrapping_mul(0x9e37_79b9_7f4a_7c15),
            ),
        }
    }

    /// No impairment in either direction.
    pub fn none() -> Self {
        Self::new(DirImpairments::default(), DirImpairments::default(), 0)
    }

    fn dir(&mut self, dir: Dir) -> &mut DirState {
        match dir {
            Dir::Up => &mut self.up,
            Dir::Down => &mut self.down,
        }
    }

    /// The configuration of `dir`.
    pub fn config(&self, dir: Dir) -> &DirImpairments {
        match dir {
            Dir::Up => &self.up.cfg,
            Dir::Down => &self.down.cfg,
        }
    }

    /// Counters of `dir`.
    pub fn counts(&self, dir: Dir) -> ImpairCounts {
        match dir {
            Dir::Up => self.up.counts,
            Dir::Down => self.down.counts,
        }
    }

    /// Apply the pipeline to one datagram arriving at `now`; `delay()` draws its delay and
    /// is called only if the datagram survives loss and the rate queue. Returns the copies
    /// (one, or two when duplicated) with their release instants, or the drop reason.
    pub fn apply(
        &mut self,
        now: f64,
        dir: Dir,
        mut payload: Vec<u8>,
        delay: impl FnOnce() -> f64,
    ) -> Result<Vec<(f64, Vec<u8>)>, DropReason> {
        let st = self.dir(dir);
        if let Some(reason) = st.lost() {
            return Err(reason);
        }
        let depart = st.depart(now, payload.len())?;
        let mut at = depart + delay();
        if !st.cfg.reorder && at < st.last_at {
            at = st.last_at;
            st.counts.fifo_held += 1;
        }
        if at.is_finite() {
            st.last_at = st.last_at.max(at);
        }
        let mut out = Vec::with_capacity(2);
        if st.chance(st.cfg.duplicate) {
            st.counts.duplicated += 1;
            let mut copy = payload.clone();
            st.corrupt(&mut copy);
            st.corrupt(&mut payload);
            out.push((at, payload));
            out.push((at, copy));
        } else {
            st.corrupt(&mut payload);
            out.push((at, payload));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn only(d: DirImpairments) -> Impairments {
        Impairments::new(d, DirImpairments::default(), 7)
    }

    fn run(imp: &mut Impairments, n: usize) -> (usize, usize, usize) {
        let (mut lost, mut burst, mut out) = (0, 0, 0);
        for i in 0..n {
            match imp.apply(i as f64, Dir::Up, vec![0; 10], || 0.0) {
                Err(DropReason::Loss) => lost += 1,
                Err(DropReason::BurstLoss) => burst += 1,
                Err(e) => panic!("{e}"),
                Ok(c) => out += c.len(),
            }
        }
        (lost, burst, out)
    }

    #[test]
    fn random_loss_rate_and_seeded() {
        let d = DirImpairments {
            loss: 0.05,
            ..Default::default()
        };
        let (lost, _, out) = run(&mut only(d), 100_000);
        assert!((4_700..5_300).contains(&lost), "{lost}");
        assert_eq!(lost + out, 100_000);
        assert_eq!(run(&mut only(d), 1000), run(&mut only(d), 1000));
        // The other direction is untouched.
        let mut imp = only(d);
        for i in 0..1000 {
            assert!(imp.apply(i as f64, Dir::Down, vec![1], || 0.0).is_ok());
        }
    }

    #[test]
    fn gilbert_loss_is_bursty_with_the_stationary_rate() {
        let g = Gilbert::parse("0.01,0.2").unwrap();
        assert_eq!((g.h, g.k), (1.0, 0.0));
        let mut imp = only(DirImpairments {
            gilbert: Some(g),
            ..Default::default()
        });
        let mut losses = Vec::new();
        for i in 0..200_000 {
            losses.push(imp.apply(i as f64, Dir::Up, vec![0], || 0.0).is_err());
        }
        let rate = losses.iter().filter(|&&l| l).count() as f64 / losses.len() as f64;
        assert!(
            (rate - g.mean_loss()).abs() < 0.006,
            "{rate} vs {}",
            g.mean_loss()
        );
        // Mean burst length 1/r = 5 (random loss at the same rate would give ~1.05).
        let bursts = losses.windows(2).filter(|w| w[0] && !w[1]).count() as f64;
        let mean_burst = losses.iter().filter(|&&l| l).count() as f64 / bursts;
        assert!((4.0..6.0).contains(&mean_burst), "{mean_burst}");
        let e = Gilbert::parse("0.1").unwrap_err().to_string();
        assert!(e.contains("expected 2 to 4 comma-separated values"), "{e}");
        let e = Gilbert::parse("0.1,2").unwrap_err().to_string();
        assert!(
            e.contains("every value must be a probability in [0, 1]"),
            "{e}"
        );
        let e = Gilbert::parse("a,b").unwrap_err().to_string();
        assert!(e.contains("expected p,r[,h,k] as numbers"), "{e}");
        assert_eq!(Gilbert::parse("0.1,0.2,0.9,0.01").unwrap().k, 0.01);
    }

    #[test]
    fn fifo_keeps_order_and_reorder_does_not() {
        let delays = [0.5, 0.1, 0.3, 0.0];
        for reorder in [true, false] {
            let mut imp = only(DirImpairments {
                reorder,
                ..Default::default()
            });
            let ats: Vec<f64> = delays
                .iter()
                .enumerate()
                .map(|(i, &d)| imp.apply(i as f64 * 0.01, Dir::Up, vec![0], || d).unwrap()[0].0)
                .collect();
            let sorted = ats.windows(2).all(|w| w[0] <= w[1]);
            assert_eq!(sorted, !reorder, "{ats:?}");
            if !reorder {
                assert_eq!(imp.counts(Dir::Up).fifo_held, 3);
                assert_eq!(ats, vec![0.5; 4]);
            }
        }
    }

    #[test]
    fn duplication_and_corruption() {
        let mut imp = only(DirImpairments {
            duplicate: 1.0,
            corrupt: 1.0,
            ..Default::default()
        });
        let orig = vec![0u8; 64];
        let out = imp.apply(1.0, Dir::Up, orig.clone(), || 0.25).unwrap();
        assert_eq!(out.len(), 2);
        for (at, p) in &out {
            assert_eq!(*at, 1.25);
            let flipped: u32 = p.iter().zip(&orig).map(|(a, b)| (a ^ b).count_ones()).sum();
            assert_eq!(flipped, 1);
        }
        assert_eq!(imp.counts(Dir::Up).duplicated, 1);
        assert_eq!(imp.counts(Dir::Up).corrupted, 2);
        // Corrupting an empty datagram is a no-op, not a panic.
        assert_eq!(imp.apply(2.0, Dir::Up, vec![], || 0.0).unwrap().len(), 2);
    }

    #[test]
    fn rate_limit_serialises_and_bounds_the_queue() {
        let mut imp = only(DirImpairments {
            rate: Some(RateLimit {
                bytes_per_s: 1000.0,
                queue: 3,
            }),
            ..Default::default()
        });
        // 100-byte datagrams take 0.1 s each; five at t = 0: three queue, two dropped.
        let mut ats = Vec::new();
        let mut drops = 0;
        for _ in 0..5 {
            match imp.apply(0.0, Dir::Up, vec![0; 100], || 0.0) {
                Ok(c) => ats.push(c[0].0),
                Err(e) => {
                    assert_eq!(e, DropReason::RateQueueFull);
                    drops += 1;
                }
            }
        }
        assert_eq!(drops, 2);
        for (a, b) in ats.iter().zip([0.1, 0.2, 0.3]) {
            assert!((a - b).abs() < 1e-12, "{ats:?}");
        }
        // At t = 0.15 one has left: room for one more, behind the others.
        let c = imp.apply(0.15, Dir::Up, vec![0; 100], || 0.0).unwrap();
        assert!((c[0].0 - 0.4).abs() < 1e-12);
        let e = DirImpairments {
            rate: Some(RateLimit {
                bytes_per_s: 0.0,
                queue: 1,
            }),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("--rate 0 must be positive"), "{e}");
    }

    #[test]
    fn delay_is_drawn_only_for_survivors() {
        let mut imp = only(DirImpairments {
            loss: 1.0,
            ..Default::default()
        });
        let mut drawn = 0;
        for _ in 0..10 {
            let _ = imp.apply(0.0, Dir::Up, vec![0], || {
                drawn += 1;
                0.0
            });
        }
        assert_eq!(drawn, 0);
    }
}
