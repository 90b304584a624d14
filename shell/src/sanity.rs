//! Warnings before a run about settings that make it miss its goal: an RTT law whose mean
//! is longer than the plant's watchdog or a tenth of its time cap, and delays that look
//! like milliseconds given as seconds (a trace of `100`, `--extra-delay 350`).

use common::rtt::{RttModel, RttSpec};
use common::scenario::{NetworkConfig, PlantSettings};

/// Draws of the law that estimate its mean and median (seeded: the same every run).
const DRAWS: usize = 2_000;

/// A delay at least this long (s) is taken for milliseconds written as seconds.
pub const MS_LIKE_S: f64 = 5.0;

/// The warnings for a run of `plant`'s settings over `net`'s law (empty when it looks sane).
pub fn warnings(plant: &PlantSettings, net: &NetworkConfig) -> Vec<String> {
    let mut w = Vec::new();
    // The law without the extra delay (the file's or the constant's own values).
    let Ok(mut base) = RttModel::new(&net.rtt, net.rtt_text.as_deref(), net.seed, 0.0) else {
        return w;
    };
    let mut draws: Vec<f64> = (0..DRAWS).map(|_| base.next_rtt()).collect();
    let median = *draws.select_nth_unstable_by(DRAWS / 2, f64::total_cmp).1;
    let mean = draws.iter().sum::<f64>() / DRAWS as f64 + net.extra_delay;
    if median >= MS_LIKE_S {
        let what = match &net.rtt {
            RttSpec::Trace(p) => format!("trace:{p}: its values"),
            RttSpec::Hist(p) => format!("hist:{p}: its bins"),
            RttSpec::Ping(p) => format!("ping:{p}: its times"),
            other => format!("--rtt {other}"),
        };
        w.push(format!(
            "{what} have a median of {median} s: are they milliseconds? The law is in \
             seconds (0.1 for 100 ms)"
        ));
    }
    if net.extra_delay >= MS_LIKE_S {
        w.push(format!(
            "--extra-delay {} is {} s: milliseconds? Write {}ms or {}",
            net.extra_delay,
            net.extra_delay,
            net.extra_delay,
            net.extra_delay / 1e3
        ));
    }
    if mean > plant.watchdog {
        w.push(format!(
            "the RTT law's mean ({mean:.3} s) is longer than the plant's watchdog \
             ({} s, --watchdog): it will stop the robot before most commands arrive",
            plant.watchdog
        ));
    }
    if mean > plant.max_time / 10.0 {
        w.push(format!(
            "the RTT law's mean ({mean:.3} s) is more than a tenth of the time cap \
             ({} s, --max-time): the run will end before the goal",
            plant.max_time
        ));
    }
    w
}

/// Log each of [`warnings`] on stderr.
pub fn warn(plant: &PlantSettings, net: &NetworkConfig) {
    for line in warnings(plant, net) {
        tracing::warn!("{line}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net(rtt: RttSpec, text: Option<&str>, extra: f64) -> NetworkConfig {
        NetworkConfig {
            rtt,
            rtt_text: text.map(str::to_string),
            extra_delay: extra,
            ..NetworkConfig::default()
        }
    }

    #[test]
    fn the_default_run_gets_no_warning() {
        let p = PlantSettings::default();
        assert_eq!(
            warnings(&p, &NetworkConfig::default()),
            Vec::<String>::new()
        );
        assert!(warnings(&p, &net(RttSpec::BuiltinIspace, None, 0.35)).is_empty());
    }

    #[test]
    fn a_trace_in_milliseconds_and_a_long_law_are_warned_about() {
        let p = PlantSettings::default();
        let ms = net(
            RttSpec::Trace("ms.txt".into()),
            Some("100\n120\n110\n"),
            0.0,
        );
        let w = warnings(&p, &ms);
        assert!(
            w[0].starts_with(
                "trace:ms.txt: its values have a median of 110 s: are they milliseconds?"
            ),
            "{w:?}"
        );
        assert!(
            w.iter()
                .any(|l| l.contains("longer than the plant's watchdog")),
            "{w:?}"
        );
        assert!(
            w.iter().any(|l| l.contains("a tenth of the time cap")),
            "{w:?}"
        );
        let w = warnings(&p, &net(RttSpec::BuiltinIspace, None, 350.0));
        assert!(
            w[0].starts_with("--extra-delay 350 is 350 s: milliseconds? Write 350ms or 0.35"),
            "{w:?}"
        );
        // A law longer than the watchdog only.
        let w = warnings(&p, &net(RttSpec::Const(1.5), None, 0.0));
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains("(1.500 s) is longer than the plant's watchdog (1 s"),
            "{w:?}"
        );
    }
}
