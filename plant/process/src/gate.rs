//! The command gate: which received commands may reach the integrator (docs/runtime.md §5).
//! Every command is judged before use; a refused one is counted by kind and dropped.
//!
//! Authority goes to the largest (epoch, controller id) seen: a controller claims it with the
//! holder's epoch + 1, and two simultaneous claims with the same epoch resolve to the larger
//! id, whatever order they arrive in. A claim that skips epochs (a stray or corrupted command
//! with a huge epoch) is refused, as is a command from anyone but the holder.

use schemas::wire::{reject, Command, PlantStatus};

/// Controllers whose last sequence number is remembered (duplicate detection).
const REMEMBERED: usize = 8;

/// Judges commands; holds the authority and the rejection counters.
#[derive(Clone, Debug)]
pub struct CommandGate {
    ranges: [[f64; 2]; 4],
    authority: Option<(u32, u32)>,
    last_sequence: [(u32, u64); REMEMBERED],
    next_slot: usize,
    /// Refused commands by kind ([`reject`]); `CLAMPED` counts accepted-but-clamped ones.
    pub rejected: [u64; reject::KINDS],
    /// Authority changes.
    pub authority_changes: u64,
}

impl CommandGate {
    /// A gate with the admissible ranges [F_e, δa, δe, δr].
    pub fn new(ranges: [[f64; 2]; 4]) -> Self {
        Self {
            ranges,
            authority: None,
            last_sequence: [(0, 0); REMEMBERED],
            next_slot: 0,
            rejected: [0; reject::KINDS],
            authority_changes: 0,
        }
    }

    /// The authority holder as (epoch, controller id).
    pub fn authority(&self) -> Option<(u32, u32)> {
        self.authority
    }

    /// Judges `c` against the newest published state `latest_state` and the newest state
    /// already answered `answered`; returns the command to use (clamped to the ranges) or
    /// `None` when it is refused.
    pub fn judge(&mut self, c: &Command, latest_state: u64, answered: u64) -> Option<Command> {
        let verdict = self.verdict(c, latest_state, answered);
        match verdict {
            Err(kind) => {
                self.rejected[kind] += 1;
                None
            }
            Ok(accepted) => Some(accepted),
        }
    }

    /// Every check first, without touching the gate's state; only an accepted command is
    /// remembered (duplicate detection) and may move the authority, so that a refused
    /// command (a stale claim, a garbage id with a huge sequence) changes nothing.
    fn verdict(&mut self, c: &Command, latest_state: u64, answered: u64) -> Result<Command, usize> {
        if c.controller_id == 0 || c.header.sequence == 0 {
            return Err(reject::MALFORMED);
        }
        if !(c.controls.iter().all(|v| v.is_finite()) && c.header.sim_time_s.is_finite()) {
            return Err(reject::NON_FINITE);
        }
        if self.is_duplicate(c.controller_id, c.header.sequence) {
            return Err(reject::DUPLICATE);
        }
        if c.answers_state == 0 || c.answers_state > latest_state {
            return Err(reject::UNKNOWN_STATE);
        }
        self.check_authority(c.epoch, c.controller_id)?;
        if c.answers_state < answered {
            return Err(reject::STALE);
        }
        self.remember(c.controller_id, c.header.sequence);
        self.take_authority(c.epoch, c.controller_id);
        Ok(self.clamped(c))
    }

    /// True when `sequence` is not newer than the last accepted one from `id`.
    fn is_duplicate(&self, id: u32, sequence: u64) -> bool {
        self.last_sequence.iter().any(|&(who, last)| who == id && sequence <= last)
    }

    fn remember(&mut self, id: u32, sequence: u64) {
        if let Some(slot) = self.last_sequence.iter_mut().find(|(who, _)| *who == id) {
            slot.1 = sequence;
            return;
        }
        self.last_sequence[self.next_slot] = (id, sequence);
        self.next_slot = (self.next_slot + 1) % REMEMBERED;
    }

    /// Whether the claim (epoch, id) may command: the holder, or a claim above it that does
    /// not skip epochs.
    fn check_authority(&self, epoch: u32, id: u32) -> Result<(), usize> {
        match self.authority {
            Some(holder) if (epoch, id) == holder => Ok(()),
            Some(holder) if (epoch, id) < holder || epoch > holder.0.saturating_add(1) => {
                Err(reject::NOT_AUTHORITY)
            }
            _ => Ok(()),
        }
    }

    fn take_authority(&mut self, epoch: u32, id: u32) {
        if self.authority != Some((epoch, id)) {
            if self.authority.is_some() {
                self.authority_changes += 1;
            }
            self.authority = Some((epoch, id));
        }
    }

    fn clamped(&mut self, c: &Command) -> Command {
        let mut out = *c;
        let mut clamped = false;
        for (v, [lo, hi]) in out.controls.iter_mut().zip(self.ranges) {
            if *v < lo || *v > hi {
                *v = v.clamp(lo, hi);
                clamped = true;
            }
        }
        if clamped {
            self.rejected[reject::CLAMPED] += 1;
        }
        out
    }

    /// Copies the authority and the counters into a status sample.
    pub fn fill(&self, s: &mut PlantStatus) {
        let (epoch, id) = self.authority.unwrap_or((0, 0));
        s.authority_epoch = epoch;
        s.authority_controller = id;
        s.authority_changes = self.authority_changes;
        s.rejected = self.rejected;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RANGES: [[f64; 2]; 4] = [[0.0, 1e5], [-0.4, 0.4], [-0.4, 0.4], [-0.5, 0.5]];

    fn cmd(id: u32, epoch: u32, seq: u64, answers: u64) -> Command {
        let mut c = Command { controller_id: id, epoch, answers_state: answers, ..Command::default() };
        c.header.sequence = seq;
        c.controls = [2e4, 0.0, 0.02, 0.0];
        c
    }

    #[test]
    fn each_kind_of_bad_command_is_refused_and_counted() {
        let mut g = CommandGate::new(RANGES);
        assert!(g.judge(&cmd(1, 1, 1, 1), 1, 0).is_some());
        assert!(g.judge(&cmd(1, 1, 1, 1), 1, 0).is_none(), "duplicate accepted");
        assert!(g.judge(&cmd(0, 1, 2, 1), 1, 0).is_none());
        let mut nan = cmd(1, 1, 3, 1);
        nan.controls[2] = f64::NAN;
        assert!(g.judge(&nan, 1, 0).is_none());
        assert!(g.judge(&cmd(1, 1, 4, 9), 1, 0).is_none(), "answer to an unpublished state");
        assert!(g.judge(&cmd(1, 1, 5, 1), 2, 2).is_none(), "stale accepted");
        let mut wild = cmd(1, 1, 6, 2);
        wild.controls[2] = 3.0;
        assert_eq!(g.judge(&wild, 2, 2).unwrap().controls[2], 0.4);
        let r = g.rejected;
        assert_eq!(
            [r[reject::DUPLICATE], r[reject::MALFORMED], r[reject::NON_FINITE], r[reject::UNKNOWN_STATE]],
            [1, 1, 1, 1]
        );
        assert_eq!([r[reject::STALE], r[reject::CLAMPED]], [1, 1]);
    }

    #[test]
    fn authority_goes_to_the_largest_epoch_then_id_whatever_the_arrival_order() {
        for order in [[2u32, 3], [3, 2]] {
            let mut g = CommandGate::new(RANGES);
            assert!(g.judge(&cmd(1, 1, 1, 1), 1, 0).is_some());
            for id in order {
                g.judge(&cmd(id, 2, 1, 1), 1, 0);
            }
            assert_eq!(g.authority(), Some((2, 3)));
            assert!(g.judge(&cmd(2, 2, 2, 1), 1, 0).is_none(), "a loser commanded");
            assert!(g.judge(&cmd(1, 1, 2, 1), 1, 0).is_none(), "the old holder commanded");
            assert!(g.judge(&cmd(3, 2, 2, 1), 1, 0).is_some());
        }
    }

    #[test]
    fn a_refused_command_changes_neither_the_authority_nor_the_duplicate_table() {
        let mut g = CommandGate::new(RANGES);
        assert!(g.judge(&cmd(5, 1, 1, 3), 3, 0).is_some());
        // A claim with the next epoch that answers an old state: stale, and no takeover.
        assert!(g.judge(&cmd(9, 2, 1, 1), 3, 3).is_none());
        assert_eq!((g.rejected[reject::STALE], g.authority(), g.authority_changes), (1, Some((1, 5)), 0));
        // A refused command with the holder's id and a huge sequence does not poison its
        // duplicate detection.
        assert!(g.judge(&cmd(5, 1, 1 << 40, 9), 3, 3).is_none(), "unknown state accepted");
        assert!(g.judge(&cmd(5, 1, 2, 3), 3, 3).is_some(), "the holder's next command was refused");
    }

    #[test]
    fn a_claim_that_skips_epochs_is_refused() {
        let mut g = CommandGate::new(RANGES);
        assert!(g.judge(&cmd(5, 7, 1, 1), 1, 0).is_some(), "the first holder may start at any epoch");
        assert!(g.judge(&cmd(9, 9, 1, 1), 1, 0).is_none(), "epoch 9 over holder epoch 7");
        assert!(g.judge(&cmd(9, u32::MAX, 2, 1), 1, 0).is_none());
        assert_eq!(g.rejected[reject::NOT_AUTHORITY], 2);
        assert_eq!(g.authority(), Some((7, 5)));
        assert!(g.judge(&cmd(9, 8, 3, 1), 1, 0).is_some(), "holder epoch + 1 takes over");
        assert_eq!((g.authority(), g.authority_changes), (Some((8, 9)), 1));
    }
}
