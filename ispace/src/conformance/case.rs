//! One conformance case's outcome ([`Case`]), the sections of `docs/PROTOCOL.md` the cases
//! cite, and the report: one line per case and a total, or JSON.

use super::expect::{expected, Role};
use serde::Serialize;

/// Sections of `docs/PROTOCOL.md` the cases check.
pub mod section {
    pub const HEADER: &str = "PROTOCOL.md §4 Header";
    pub const VERSIONS: &str = "PROTOCOL.md §7 Versions and packet kinds";
    pub const CHECKS: &str = "PROTOCOL.md §8 Receiving: the checks in order";
    pub const AUTH: &str = "PROTOCOL.md §9 Authenticated packets";
    pub const REPLAY: &str = "PROTOCOL.md §9.3 Replay window";
    pub const SESSIONS: &str = "PROTOCOL.md §10 Sessions and epochs";
    pub const SAMPLING: &str = "PROTOCOL.md §11.1 Sampling and stop-and-wait";
    pub const RESEND: &str = "PROTOCOL.md §11.2 Resend";
    pub const ACCEPT: &str = "PROTOCOL.md §11.3 Accepting a command";
    pub const WATCHDOG: &str = "PROTOCOL.md §11.4 Watchdog and end of run";
    pub const ANSWER: &str = "PROTOCOL.md §12.1 Answering a sample";
    pub const REPLY_SEQ: &str = "PROTOCOL.md §12.2 Reply numbering";
    pub const AMPLIFICATION: &str = "PROTOCOL.md §12.3 Address validation";
    pub const TIMESTAMPS: &str = "PROTOCOL.md §13 Timestamps";
    pub const DONE: &str = "PROTOCOL.md §14 FLAG_DONE";
    pub const VECTORS: &str = "PROTOCOL.md §17 Test vectors";
    pub const REFERENCE: &str = "PROTOCOL.md §19 Reference packet";
    pub const LOOP: &str = "PROTOCOL.md §2 The loop";
    pub const LOOP_PERIODIC: &str = "PROTOCOL.md §11.5 The loop: stop-and-wait or periodic";
    pub const COOKIE: &str = "PROTOCOL.md §20 Address validation";
}

/// A case's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Verdict {
    #[serde(rename = "pass")]
    Pass,
    #[serde(rename = "fail")]
    Fail,
    /// The case does not apply to this peer (e.g. a keyed case without a key).
    #[serde(rename = "n/a")]
    NotApplicable,
}

/// One case: what it checks, where the rule is written, and what was seen.
#[derive(Debug, Clone, Serialize)]
pub struct Case {
    pub id: &'static str,
    pub section: &'static str,
    pub result: Verdict,
    /// What was seen.
    pub detail: String,
    /// What the case expects of the peer ([`super::expect`]).
    pub expected: &'static str,
}

/// Every case run, in order.
#[derive(Debug, Default, Serialize)]
pub struct Report {
    pub cases: Vec<Case>,
    pub passed: usize,
    pub failed: usize,
    /// The peer under test (whose expectations the cases state).
    #[serde(skip)]
    pub role: Role,
}

impl Report {
    /// An empty report of the cases run against a `role`.
    pub fn new(role: Role) -> Self {
        Self {
            role,
            ..Self::default()
        }
    }

    /// Nothing came back from the peer at all: one failed case, `reachable`, saying so,
    /// instead of every case failing for the same reason.
    pub fn unreachable(role: Role, seen: String) -> Self {
        let mut r = Self::new(role);
        r.check("reachable", section::LOOP, Err(seen));
        r
    }

    /// Record case `id`: `Ok(seen)` passes, `Err(seen)` fails.
    pub fn check(&mut self, id: &'static str, section: &'static str, r: Result<String, String>) {
        let (result, detail) = match r {
            Ok(d) => (Verdict::Pass, d),
            Err(d) => (Verdict::Fail, d),
        };
        self.push(id, section, result, detail);
    }

    /// Record case `id` as not applicable, and why.
    pub fn not_applicable(&mut self, id: &'static str, section: &'static str, why: &str) {
        self.push(id, section, Verdict::NotApplicable, why.to_string());
    }

    fn push(&mut self, id: &'static str, section: &'static str, result: Verdict, detail: String) {
        match result {
            Verdict::Pass => self.passed += 1,
            Verdict::Fail => self.failed += 1,
            Verdict::NotApplicable => {}
        }
        self.cases.push(Case {
            id,
            section,
            result,
            detail,
            expected: expected(self.role, id),
        });
    }

    /// One line per case and the total.
    pub fn text(&self) -> String {
        let mut out = String::new();
        for c in &self.cases {
            let tag = match c.result {
                Verdict::Pass => "pass",
                Verdict::Fail => "FAIL",
                Verdict::NotApplicable => "n/a ",
            };
            out.push_str(&format!(
                "{tag}  {:<28} {:<44} {}",
                c.id, c.section, c.detail
            ));
            if c.result == Verdict::Fail {
                out.push_str(&format!("; expected: {}", c.expected));
            }
            out.push('\n');
        }
        let na = self.cases.len() - self.passed - self.failed;
        out.push_str(&format!(
            "total: {} passed, {} failed, {na} not applicable, of {} cases\n",
            self.passed,
            self.failed,
            self.cases.len()
        ));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_counts_and_json_shape() {
        let mut r = Report::new(Role::Controller);
        r.check("a", section::HEADER, Ok("seen".into()));
        r.check("b", section::DONE, Err("not seen".into()));
        r.not_applicable("c", section::AUTH, "no key");
        assert_eq!((r.passed, r.failed), (1, 1));
        let v = serde_json::to_value(&r).unwrap();
        assert_eq!(v["cases"][2]["result"], "n/a");
        assert_eq!(v["cases"][1]["section"], section::DONE);
        assert_eq!(v["failed"], 1);
        assert_eq!(v["cases"][1]["expected"], "the rule of its section");
        assert!(r
            .text()
            .contains("not seen; expected: the rule of its section\n"));
        let u = Report::unreachable(Role::Plant, "nothing".into());
        assert_eq!((u.cases.len(), u.failed), (1, 1));
        assert_eq!(
            u.cases[0].expected,
            "a first sample from the plant under test at the --listen address"
        );
        assert!(r
            .text()
            .ends_with("total: 1 passed, 1 failed, 1 not applicable, of 3 cases\n"));
    }
}
