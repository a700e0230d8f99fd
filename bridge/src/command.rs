//! One command of the bring-up to an autopilot: a COMMAND_LONG sent and its COMMAND_ACK awaited,
//! again after a pause that doubles each time (bounded) when the answer is
//! MAV_RESULT_TEMPORARILY_REJECTED ("try again later", as PX4 answers OFFBOARD before its
//! offboard signal is fresh) or no answer came; DENIED, UNSUPPORTED, FAILED and the like are
//! final. Every attempt and its answer is recorded ([`CommandLog`], in the summary).

use std::time::Duration;

use mavlink::dialects::common::{MavCmd, MavMessage, MavResult};
use serde::Serialize;
use uam_rt::now_ns;

use crate::link::Link;
use crate::modes::result_name;
use crate::slots::{inc, Shared};

const MS: u64 = 1_000_000;

/// How one attempt was answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    Accepted,
    /// TEMPORARILY_REJECTED: try again.
    Later,
    /// Any other MAV_RESULT (its number): final.
    Refused(u8),
    NoAck,
    /// The link had no peer yet (`udpin` before the autopilot's first frame).
    NotSent,
    /// The socket refused to send (on UDP a passing condition, e.g. an ICMP error reported).
    SendFailed,
}

impl Answer {
    pub fn name(self) -> &'static str {
        match self {
            Answer::Accepted => result_name(MavResult::MAV_RESULT_ACCEPTED as u8),
            Answer::Later => result_name(MavResult::MAV_RESULT_TEMPORARILY_REJECTED as u8),
            Answer::Refused(r) => result_name(r),
            Answer::NoAck => "no COMMAND_ACK",
            Answer::NotSent => "not sent (no peer yet)",
            Answer::SendFailed => "send failed",
        }
    }
    fn retry(self) -> bool {
        matches!(
            self,
            Answer::Later | Answer::NoAck | Answer::NotSent | Answer::SendFailed
        )
    }
}

/// One attempt: when it was sent (ms since the bring-up began), its answer, and how long the
/// answer took (none: no answer).
#[derive(Debug, Clone, Serialize)]
pub struct Attempt {
    pub sent_ms: u64,
    pub answer: &'static str,
    pub answer_ms: Option<u64>,
}

/// Every attempt of one command.
#[derive(Debug, Clone, Serialize)]
pub struct CommandLog {
    pub command: String,
    pub accepted: bool,
    pub attempts: Vec<Attempt>,
}

/// How the attempts of one command are paced and bounded.
#[derive(Debug, Clone, Copy)]
pub struct Policy {
    pub attempts: u32,
    pub ack_timeout_ns: u64,
    pub backoff_ns: u64,
    pub backoff_max_ns: u64,
    /// The bring-up's deadline (CLOCK_MONOTONIC) and its start (for `sent_ms`).
    pub until_ns: u64,
    pub t_begin_ns: u64,
}

impl Policy {
    /// The pause after attempt `n` (1-based) before the next one.
    pub fn pause_ns(&self, n: u32) -> u64 {
        let doubled = self
            .backoff_ns
            .saturating_mul(1u64 << (n.saturating_sub(1)).min(32));
        doubled.min(self.backoff_max_ns)
    }
}

/// One attempt: sends `msg`, waits up to the ack timeout (and the deadline) for its answer.
fn attempt(link: &Link, sh: &Shared, msg: &MavMessage, cmd: MavCmd, p: &Policy) -> Answer {
    let sent = now_ns();
    match link.send(msg) {
        Ok(true) => inc(&sh.counters.commands_tx),
        Ok(false) => return Answer::NotSent,
        Err(_) => {
            inc(&sh.counters.send_errors);
            return Answer::SendFailed;
        }
    }
    let until = (sent + p.ack_timeout_ns).min(p.until_ns);
    while now_ns() < until {
        if let Some(a) = sh.ack_since(cmd, sent) {
            match a.result {
                r if r == MavResult::MAV_RESULT_ACCEPTED as u8 => return Answer::Accepted,
                r if r == MavResult::MAV_RESULT_TEMPORARILY_REJECTED as u8 => return Answer::Later,
                // Being worked on: the final answer follows.
                r if r == MavResult::MAV_RESULT_IN_PROGRESS as u8 => {}
                r => return Answer::Refused(r),
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Answer::NoAck
}

/// Sends `msg` until it is accepted, finally refused, out of attempts or past the deadline;
/// `note` gets one line per attempt. The log holds every attempt; the answer is the last one.
pub fn run(
    link: &Link,
    sh: &Shared,
    what: &str,
    msg: &MavMessage,
    cmd: MavCmd,
    p: &Policy,
    mut note: impl FnMut(String),
) -> (CommandLog, Answer) {
    let mut log = CommandLog {
        command: what.to_string(),
        accepted: false,
        attempts: Vec::new(),
    };
    let mut n = 0u32;
    loop {
        n += 1;
        let sent = now_ns();
        let a = attempt(link, sh, msg, cmd, p);
        let took = now_ns() - sent;
        let answered = matches!(a, Answer::Accepted | Answer::Later | Answer::Refused(_));
        log.attempts.push(Attempt {
            sent_ms: sent.saturating_sub(p.t_begin_ns) / MS,
            answer: a.name(),
            answer_ms: answered.then_some(took / MS),
        });
        let pause = p.pause_ns(n);
        let again = a.retry() && n < p.attempts && now_ns() + pause < p.until_ns;
        note(format!(
            "{what}: attempt {n}: {}{}{}",
            a.name(),
            if answered {
                format!(" after {} ms", took / MS)
            } else if a == Answer::NoAck {
                format!(" within {} ms", p.ack_timeout_ns / MS)
            } else {
                String::new()
            },
            if again {
                format!("; again in {} ms", pause / MS)
            } else {
                String::new()
            }
        ));
        if !again {
            log.accepted = a == Answer::Accepted;
            return (log, a);
        }
        std::thread::sleep(Duration::from_nanos(pause));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pause_doubles_up_to_its_bound() {
        let p = Policy {
            attempts: 20,
            ack_timeout_ns: 0,
            backoff_ns: 100 * MS,
            backoff_max_ns: 1000 * MS,
            until_ns: 0,
            t_begin_ns: 0,
        };
        let ms: Vec<u64> = (1..=6).map(|n| p.pause_ns(n) / MS).collect();
        assert_eq!(ms, [100, 200, 400, 800, 1000, 1000]);
        assert_eq!(p.pause_ns(u32::MAX), 1000 * MS);
    }

    #[test]
    fn only_try_later_and_silence_are_retried() {
        for a in [
            Answer::Later,
            Answer::NoAck,
            Answer::NotSent,
            Answer::SendFailed,
        ] {
            assert!(a.retry(), "{a:?}");
        }
        for r in [2u8, 3, 4, 6] {
            assert!(!Answer::Refused(r).retry(), "{r}");
        }
        assert!(!Answer::Accepted.retry());
        assert_eq!(Answer::Later.name(), "MAV_RESULT_TEMPORARILY_REJECTED");
        assert_eq!(Answer::Refused(2).name(), "MAV_RESULT_DENIED");
    }
}
