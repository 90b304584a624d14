//! The progress display of `ispace run`, fed by the plant's `progress {json}` lines.

use std::io::{IsTerminal, Write};

/// Renders progress to stderr: a redrawn line on a terminal, a line every few seconds
/// otherwise (logs, CI).
pub struct Progress {
    tty: bool,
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
            tty: std::io::stderr().is_terminal(),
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
        let filled = (frac * 30.0).round() as usize;
        let bar: String = "#".repeat(filled) + &" ".repeat(30 - filled);
        let text = format!(
            "[{bar}] {:3.0}%  s {s:4.2}/{len:4.2} m  t {t:6.1} s  rtt {rtt}  J1 {j1:.4}",
            frac * 100.0
        );
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r{text}\x1b[K");
        } else if t - self.last_plain >= 5.0 {
            self.last_plain = t;
            let _ = writeln!(err, "{text}");
        }
        let _ = err.flush();
    }

    /// End the display (newline after a redrawn line).
    pub fn finish(&mut self) {
        if self.tty {
            let _ = writeln!(std::io::stderr());
        }
    }
}
