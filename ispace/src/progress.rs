//! Every progress bar of `ispace`, in one style ([`bar`], indicatif): the lab's job pool
//! ([`crate::lab::pool`]) and `ispace run`'s display ([`Progress`]), fed by the plant's
//! `progress {json}` lines.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::{IsTerminal, Write};

/// The one style of every bar: `label [####      ] done/total message`.
pub fn style() -> ProgressStyle {
    ProgressStyle::with_template("{prefix:14} [{bar:30}] {pos}/{len} {msg}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("## ")
}

/// A bar of `len` steps named `label` on stderr, hidden when `quiet` (indicatif also
/// hides it when stderr is not a terminal).
pub fn bar(label: &str, len: u64, quiet: bool) -> ProgressBar {
    let target = match quiet {
        true => ProgressDrawTarget::hidden(),
        false => ProgressDrawTarget::stderr(),
    };
    let bar = ProgressBar::with_draw_target(Some(len), target)
        .with_style(style())
        .with_prefix(label.to_string());
    bar.tick();
    bar
}

/// Renders `ispace run`'s progress to stderr: a bar ([`bar`]: percent of the path, and
/// the figures) on a terminal, a line every few seconds otherwise (logs, CI).
pub struct Progress {
    bar: Option<ProgressBar>,
    last_plain: f64,
}

impl Default for Progress {
    fn default() -> Self {
        Self::new()
    }
}

impl Progress {
    pub fn new() -> Self {
        Self {
            bar: std::io::stderr()
                .is_terminal()
                .then(|| bar("run", 100, false)),
            last_plain: f64::NEG_INFINITY,
        }
    }

    /// Show one `progress` line from the plant; other lines are ignored.
    pub fn handle_line(&mut self, line: &str) {
        let Some(json) = line.strip_prefix("progress ") else {
            return;
        };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(json) else {
            return;
        };
        let get = |k: &str| v.get(k).and_then(|x| x.as_f64());
        let (t, s, len, j1) = (
            get("t").unwrap_or(0.0),
            get("s").unwrap_or(0.0),
            get("length").unwrap_or(1.0).max(1e-9),
            get("j1").unwrap_or(0.0),
        );
        let rtt = get("rtt")
            .map(|r| format!("{:5.1} ms", r * 1e3))
            .unwrap_or_else(|| "   -    ".into());
        let frac = (s / len).clamp(0.0, 1.0);
        let figures = format!("s {s:4.2}/{len:4.2} m  t {t:6.1} s  rtt {rtt}  J1 {j1:.4}");
        if let Some(b) = &self.bar {
            b.set_position((frac * 100.0).round() as u64);
            b.set_message(figures);
        } else if t - self.last_plain >= 5.0 {
            self.last_plain = t;
            let filled = (frac * 30.0).round() as usize;
            let bar: String = "#".repeat(filled) + &" ".repeat(30 - filled);
            let mut err = std::io::stderr().lock();
            let _ = writeln!(err, "[{bar}] {:3.0}%  {figures}", frac * 100.0);
            let _ = err.flush();
        }
    }

    /// End the display (the bar stays, at its last figures).
    pub fn finish(&mut self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}
