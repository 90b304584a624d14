//! [`RttModel`]: the seeded RTT source built from an [`RttSpec`] (plus the text of its file,
//! read by the caller), a seed and an `extra_delay` added to every RTT (the dissertation's
//! Chapter V "+0.35 s" case). Randomness: `ChaCha8Rng::seed_from_u64(seed)`, so a seed
//! fixes the whole RTT sequence on every platform.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{Histogram, RttError, RttSpec, Trace, MAX_RTT_S};

#[derive(Debug, Clone)]
enum Source {
    Const(f64),
    Hist(Histogram),
    Trace { trace: Trace, pos: usize },
}

/// A stream of RTTs (seconds), `rtt = base + extra_delay`.
#[derive(Debug, Clone)]
pub struct RttModel {
    source: Source,
    extra_delay: f64,
    rng: ChaCha8Rng,
    label: String,
    seed: u64,
}

impl RttModel {
    /// Build a model. `file_text` must hold the contents of `spec.file()` for `hist:` and
    /// `trace:` specs (it is ignored otherwise). `extra_delay` (s) must be finite and >= 0.
    pub fn new(
        spec: &RttSpec,
        file_text: Option<&str>,
        seed: u64,
        extra_delay: f64,
    ) -> Result<Self, RttError> {
        let need_text = || {
            file_text.ok_or_else(|| RttError::Content {
                what: "rtt model",
                msg: format!("{} needs the file's text", spec.label()),
            })
        };
        let source = match spec {
            RttSpec::None => Source::Const(0.0),
            RttSpec::Const(v) => Source::Const(*v),
            RttSpec::BuiltinIspace => Source::Hist(Histogram::ispace()),
            RttSpec::Hist(_) => Source::Hist(Histogram::from_csv_str(need_text()?)?),
            RttSpec::Trace(_) => Source::Trace {
                trace: Trace::from_str_text(need_text()?)?,
                pos: 0,
            },
        };
        Self::build(source, spec.label(), seed, extra_delay)
    }

    /// A model sampling `hist` directly (label `label`).
    pub fn from_histogram(
        hist: Histogram,
        label: &str,
        seed: u64,
        extra_delay: f64,
    ) -> Result<Self, RttError> {
        Self::build(Source::Hist(hist), label.to_string(), seed, extra_delay)
    }

    fn build(source: Source, label: String, seed: u64, extra_delay: f64) -> Result<Self, RttError> {
        if !(extra_delay.is_finite() && (0.0..=MAX_RTT_S).contains(&extra_delay)) {
            return Err(RttError::Spec {
                what: "extra delay",
                input: extra_delay.to_string(),
                msg: "must be finite, >= 0 and <= 3600 s".into(),
            });
        }
        if let Source::Const(v) = source {
            if !(v.is_finite() && (0.0..=MAX_RTT_S).contains(&v)) {
                return Err(RttError::Spec {
                    what: "constant rtt",
                    input: v.to_string(),
                    msg: "must be finite, >= 0 and <= 3600 s".into(),
                });
            }
        }
        Ok(Self {
            source,
            extra_delay,
            rng: ChaCha8Rng::seed_from_u64(seed),
            label,
            seed,
        })
    }

    /// The next RTT (seconds, >= 0).
    pub fn next_rtt(&mut self) -> f64 {
        let base = match &mut self.source {
            Source::Const(v) => *v,
            Source::Hist(h) => h.sample(&mut self.rng),
            Source::Trace { trace, pos } => {
                let v = trace.at(*pos);
                *pos = (*pos + 1) % trace.len();
                v
            }
        };
        base + self.extra_delay
    }

    /// Report label: the spec, plus `+EXTRAs` when an extra delay is set.
    pub fn label(&self) -> String {
        if self.extra_delay > 0.0 {
            format!("{}+{}s", self.label, self.extra_delay)
        } else {
            self.label.clone()
        }
    }

    /// The constant added to every RTT (s).
    pub fn extra_delay(&self) -> f64 {
        self.extra_delay
    }

    /// The seed the RNG was built from.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The histogram behind this model, if it samples one.
    pub fn histogram(&self) -> Option<&Histogram> {
        match &self.source {
            Source::Hist(h) => Some(h),
            _ => None,
        }
    }

    /// The trace behind this model, if it replays one.
    pub fn trace(&self) -> Option<&Trace> {
        match &self.source {
            Source::Trace { trace, .. } => Some(trace),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(spec: &str, text: Option<&str>, seed: u64, extra: f64) -> RttModel {
        RttModel::new(&RttSpec::parse(spec).unwrap(), text, seed, extra).unwrap()
    }

    #[test]
    fn same_seed_same_sequence_other_seed_differs() {
        let a: Vec<f64> = {
            let mut m = model("builtin:ispace", None, 7, 0.0);
            (0..50).map(|_| m.next_rtt()).collect()
        };
        let b: Vec<f64> = {
            let mut m = model("builtin:ispace", None, 7, 0.0);
            (0..50).map(|_| m.next_rtt()).collect()
        };
        let c: Vec<f64> = {
            let mut m = model("builtin:ispace", None, 8, 0.0);
            (0..50).map(|_| m.next_rtt()).collect()
        };
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.iter().all(|&x| (0.21..0.281).contains(&x)));
    }

    #[test]
    fn extra_delay_shifts_every_rtt() {
        let mut plain = model("builtin:ispace", None, 3, 0.0);
        let mut shifted = model("builtin:ispace", None, 3, 0.35);
        for _ in 0..100 {
            assert!((shifted.next_rtt() - plain.next_rtt() - 0.35).abs() < 1e-12);
        }
        assert_eq!(shifted.label(), "builtin:ispace+0.35s");
        assert_eq!(plain.label(), "builtin:ispace");
    }

    #[test]
    fn const_none_and_trace_wrap() {
        let mut c = model("const:236.9ms", None, 0, 0.0);
        assert!((c.next_rtt() - 0.2369).abs() < 1e-15);
        let mut n = model("none", None, 0, 0.1);
        assert_eq!(n.next_rtt(), 0.1);
        let mut t = model("trace:x", Some("0.1\n0.2\n0.3\n"), 0, 0.0);
        let got: Vec<f64> = (0..7).map(|_| t.next_rtt()).collect();
        assert_eq!(got, vec![0.1, 0.2, 0.3, 0.1, 0.2, 0.3, 0.1]);
    }

    #[test]
    fn hist_file_text_is_used() {
        let mut h = model("hist:x", Some("0.5,0.6,1\n"), 1, 0.0);
        for _ in 0..100 {
            let x = h.next_rtt();
            assert!((0.5..0.6).contains(&x));
        }
        assert!(h.histogram().is_some());
    }

    #[test]
    fn errors() {
        let spec = RttSpec::parse("hist:x").unwrap();
        assert!(RttModel::new(&spec, None, 0, 0.0)
            .unwrap_err()
            .to_string()
            .contains("needs the file"));
        // "bad" reads as a header word, so the text has no bins.
        let e = RttModel::new(&spec, Some("bad"), 0, 0.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("histogram: no bins"), "{e}");
        let none = RttSpec::None;
        let e = RttModel::new(&none, None, 0, -0.1).unwrap_err().to_string();
        assert!(
            e.contains("invalid extra delay '-0.1': must be finite, >= 0"),
            "{e}"
        );
        let e = RttModel::new(&none, None, 0, f64::NAN)
            .unwrap_err()
            .to_string();
        assert!(e.contains("invalid extra delay 'NaN'"), "{e}");
        let e = RttModel::new(&RttSpec::Const(-1.0), None, 0, 0.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("invalid constant rtt '-1': must be finite, >= 0"),
            "{e}"
        );
    }
}
