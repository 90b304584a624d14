//! What each case expects of the peer, in one sentence: printed on a FAIL line beside what
//! was seen, and in the JSON report. The rule itself is in the case's section of
//! `docs/PROTOCOL.md`.

/// Which peer is under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Role {
    #[default]
    Controller,
    Plant,
}

/// The expectation of case `id` of a `role` under test.
pub fn expected(role: Role, id: &str) -> &'static str {
    if let Some(e) = shared(role, id) {
        return e;
    }
    match role {
        Role::Controller => controller(id),
        Role::Plant => plant(id),
    }
}

fn shared(role: Role, id: &str) -> Option<&'static str> {
    let dropped = match role {
        Role::Controller => "dropped without an answer, and the next intact sample answered",
        Role::Plant => "refused (not applied), and the genuine answer then applied",
    };
    let e = match id {
        "reachable" => match role {
            Role::Controller => "an answer to a sample from the address under test",
            Role::Plant => "a first sample from the plant under test at the --listen address",
        },
        id if id.starts_with("malformed.") => dropped,
        "auth.unauthenticated" => match role {
            Role::Controller => "with a key, a plain (unsealed) sample dropped without an answer",
            Role::Plant => "with a key, a plain (unsealed) answer refused",
        },
        "auth.bad_tag" => "with a key, a packet whose tag does not match the key refused",
        "auth.replay" => "with a key, a header seq already seen refused (replay window)",
        "auth.sealed_without_key" => "without a key, a sealed packet refused",
        _ => return None,
    };
    Some(e)
}

fn controller(id: &str) -> &'static str {
    match id {
        "vectors" => "the sensor test vector answered with a control packet that decodes",
        "session.start" => {
            "sample 1 of a new session answered with one control packet of the exact length (sealed: 32 bytes more)"
        }
        "answer.echo" => "every sample answered, echoing its plant id, epoch, sample_seq and sample time",
        "answer.once" => "one answer per sample, never a second one",
        "answer.every" => "samples sent back to back each answered once, in order, whatever the loop",
        "reference.plan" => {
            "with stream, reference packets whose plans decode, validate and outlast the round trip"
        }
        "reply.seq" => "the answers' header seq rising within the session",
        "timestamps" => "ctrl_recv_ns and ctrl_send_ns on the controller's clock, received before sent",
        "resend.fresh_sample" => "after lost samples, the next (fresh) sample answered",
        "stale.sample" => "a sample older than one answered dropped without an answer",
        "duplicate.sample" => "the same datagram a second time dropped without an answer",
        "stale.seq_jump" => "a sample_seq more than 2^24 ahead dropped without an answer",
        "epoch.new" => "sample 1 of a higher epoch starting a new session, answered",
        "epoch.old" => {
            "keyed: a sample of an older epoch dropped; unkeyed: it starts a new session, answered"
        }
        "session.plant_id" => "two plant ids on one address kept as two sessions, both answered",
        "done.flag" => "no FLAG_DONE away from the goal; at the goal, FLAG_DONE with a (0, 0) command",
        "done.repeat" => "after FLAG_DONE, each later sample answered with FLAG_DONE and (0, 0) again",
        "amplification.budget" => {
            "to an address not yet validated, at most 3 times the bytes received from it; all answered once validated"
        }
        "cookie.replay_elsewhere" => {
            "keyed: a sample already taken, sent again from another address, dropped without an answer"
        }
        "cookie.migration" => {
            "keyed: a new address answered with a cookie reply first, then, with the cookie, at the new address"
        }
        _ => "the rule of its section",
    }
}

fn plant(id: &str) -> &'static str {
    match id {
        "session.start" => "a first sample reporting no applied command and no RTT yet",
        "stop_and_wait" => "no new sample while one is unanswered, before the resend timeout",
        "resend" => {
            "an unanswered sample followed by a fresh one after a resend timeout of at least 50 ms"
        }
        "command.applied" => "an answer applied: the next sample reports its sample_seq and speeds",
        "timestamps" => "the next sample reporting the round trip of the answer it applied",
        "stale.command" => "an answer to an older sample, after one to a later sample, refused",
        "duplicate.command" => "the same answer a second time not applied again",
        "echo.mismatch" => "an answer echoing a wrong sample time refused",
        "echo.unknown_sample" => "an answer to a sample never sent refused",
        "epoch.wrong" => "an answer of another epoch refused",
        "plant_id.wrong" => "an answer for another plant id refused",
        "reference.applied" => "with stream, a plan answering its sample tracked and applied",
        "reference.malformed" => "malformed reference packets refused, by every plant",
        "header.seq" => "the header seq of the plant's datagrams rising",
        "done.stop" => {
            "fresh samples up to FLAG_DONE; after it, the robot stopped and no more samples"
        }
        "sample_seq.first" => "the epoch's first sample numbered 1",
        "goal" => {
            "--to-goal: driven through the goal without FLAG_DONE, the plant ends the run there (no sample after one at the goal)"
        }
        "periodic.sampling" => {
            "periodic loop: unanswered, a sample every tick, numbered on, applying nothing"
        }
        "watchdog" => {
            "with no command for the watchdog time, the robot stopped while sampling goes on"
        }
        _ => "the rule of its section",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_has_its_own_expectation() {
        let controller = [
            "vectors",
            "session.start",
            "answer.echo",
            "answer.once",
            "answer.every",
            "reference.plan",
            "reply.seq",
            "timestamps",
            "resend.fresh_sample",
            "stale.sample",
            "duplicate.sample",
            "stale.seq_jump",
            "epoch.new",
            "epoch.old",
            "session.plant_id",
            "done.flag",
            "done.repeat",
        ];
        let plant = [
            "session.start",
            "stop_and_wait",
            "resend",
            "command.applied",
            "timestamps",
            "stale.command",
            "duplicate.command",
            "echo.mismatch",
            "echo.unknown_sample",
            "epoch.wrong",
            "plant_id.wrong",
            "reference.applied",
            "reference.malformed",
            "header.seq",
            "done.stop",
            "sample_seq.first",
            "goal",
            "watchdog",
            "periodic.sampling",
        ];
        let shared = [
            "reachable",
            "auth.unauthenticated",
            "auth.bad_tag",
            "auth.replay",
            "auth.sealed_without_key",
        ];
        let mut ids: Vec<(Role, &str)> =
            controller.iter().map(|i| (Role::Controller, *i)).collect();
        ids.extend(plant.iter().map(|i| (Role::Plant, *i)));
        for role in [Role::Controller, Role::Plant] {
            ids.extend(shared.iter().map(|i| (role, *i)));
            ids.extend(super::super::craft::CLASSES.iter().map(|i| (role, *i)));
        }
        for (role, id) in ids {
            assert_ne!(
                expected(role, id),
                "the rule of its section",
                "{role:?} {id}"
            );
        }
    }
}
