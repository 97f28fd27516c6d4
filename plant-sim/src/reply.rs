//! Waiting for the controller's answer to one sample: the I/O around [`CommandHold`], which
//! decides what each received command means.
//! This module receives, polls and sleeps, and asks the link whether the controller is still
//! connected or alive.
//!
//! * Lock-step: a blocking receive in slices of [`LOCKSTEP_SLICE_NS`]; after each empty slice
//!   the controller's liveness is checked (`peer_alive`, which allocates: after a timeout
//!   only). A lost controller is waited for without a deadline (the loss timeout bounds the
//!   wait, a signal ends it); when a new one connects, the current sample is sent again (our
//!   history reaches it with this send) and the wait starts over with the peer timeout.
//! * Real time, busy-poll: a spinning receive until the deadline.
//! * Real time, event: the plant polls for the answer (spinning for [`POLL_SPIN_NS`] after the
//!   send, when the answer usually comes, then `try_recv` and a sleep of [`POLL_SLEEP_NS`])
//!   instead of blocking on the event. iceoryx2's event wait times out through the socket
//!   receive timeout, which the kernel rounds up to its tick (4 ms at HZ=250: a 1 ms timeout
//!   takes about 8 ms), so a blocking wait for a command that does not come would overrun the
//!   next deadline by several periods.

use std::sync::atomic::AtomicBool;
use std::time::Duration;

use grasp_config::TimingMode;
use grasp_ipc::{cleanup_dead_nodes, LinkError, PlantLink, SensorSample, WaitMode};
use grasp_rt as rt;
use grasp_rt::clock::sleep_until_ns;

use crate::hold::{CommandHold, HoldError, Reply, WaitStep};
use crate::recorder::Recorder;
use crate::run::RunError;

/// Lock-step: the slice of the wait between two liveness checks of the controller, ns.
pub const LOCKSTEP_SLICE_NS: u64 = 100_000_000;

/// Real time, event wait mode: spin this long after the send before polling with sleeps, ns.
pub const POLL_SPIN_NS: u64 = 200_000;

/// Real time, event wait mode: the sleep between two polls, ns.
pub const POLL_SLEEP_NS: u64 = 50_000;

/// While the controller is lost: the sleep between two checks for a new one, ns.
pub const LOST_POLL_NS: u64 = 500_000;

/// What the wait for an answer works with.
pub struct Waiting<'a> {
    /// The link.
    pub link: &'a mut PlantLink,
    /// The command hold, told what came.
    pub hold: &'a mut CommandHold,
    /// Where the latency of the answer goes.
    pub recorder: &'a mut Recorder,
    /// The termination flag.
    pub stop: &'a AtomicBool,
    /// How long to wait for an answer after a new controller connected (lock-step), ns.
    pub peer_timeout_ns: u64,
}

impl Waiting<'_> {
    /// Waits until `until_ns` (CLOCK_MONOTONIC) for the answer to `sample` (sequence number
    /// `seq`), sent at `sent_ns`. In lock-step the wait is extended while the controller is
    /// lost.
    ///
    /// # Errors
    /// The link failed, the controller speaks another protocol, it is gone and the run does
    /// not wait (any more) for another, or a signal arrived while waiting for a new one.
    pub fn answer(
        &mut self,
        seq: u64,
        sample: &SensorSample,
        until_ns: u64,
        sent_ns: u64,
    ) -> Result<Reply, RunError> {
        let mode = self.hold.config().mode;
        let mut until = until_ns;
        self.hold.start_wait();
        loop {
            let now = rt::monotonic_ns();
            if self.hold.gave_up(now) {
                return Err(RunError::ControllerGone { seq });
            }
            let lost = self.hold.is_lost();
            if lost && mode == TimingMode::Lockstep {
                if rt::terminated(self.stop) {
                    return Err(RunError::Interrupted { cycles: seq });
                }
                until = now.saturating_add(LOCKSTEP_SLICE_NS);
            }
            if now >= until {
                return Ok(Reply::Nothing);
            }
            if lost {
                if self.link.peer_connected() {
                    self.hold.controller_back(seq, rt::monotonic_ns());
                    if mode == TimingMode::Lockstep {
                        // Our history reaches the new controller with this send.
                        let _ = self.link.send(*sample);
                        until = rt::monotonic_ns().saturating_add(self.peer_timeout_ns);
                    }
                    continue;
                }
                sleep_until_ns(until.min(now.saturating_add(LOST_POLL_NS)));
                continue;
            }
            let left = Duration::from_nanos(until - now);
            let got = match mode {
                TimingMode::Lockstep => self
                    .link
                    .recv_timeout(left.min(Duration::from_nanos(LOCKSTEP_SLICE_NS))),
                TimingMode::Realtime if self.link.wait_mode() == WaitMode::Event => {
                    match self.link.try_recv() {
                        // Its ports left the services: gone cleanly (a dead peer keeps them
                        // until it is cleaned up). Two atomic loads.
                        Ok(None) if !self.link.peer_connected() => Err(LinkError::PeerGone),
                        Ok(None) => {
                            if now.saturating_sub(sent_ns) < POLL_SPIN_NS {
                                std::hint::spin_loop();
                            } else {
                                sleep_until_ns(until.min(now.saturating_add(POLL_SLEEP_NS)));
                            }
                            continue;
                        }
                        other => other,
                    }
                }
                TimingMode::Realtime => self.link.recv_timeout(left),
            };
            let step = match got {
                Ok(Some(c)) => self.hold.on_command(&c, seq),
                Ok(None) => {
                    if mode == TimingMode::Lockstep && !self.link.peer_alive() {
                        let dead = self.link.peer_connected();
                        lose(self.hold, seq, dead)?;
                    }
                    WaitStep::Continue
                }
                Err(LinkError::PeerGone) => {
                    lose(self.hold, seq, false)?;
                    WaitStep::Continue
                }
                Err(LinkError::Decode(e)) => self.hold.on_refused(&e)?,
                Err(e) => return Err(e.into()),
            };
            if let WaitStep::Done(reply) = step {
                if let Reply::Answer(_) = reply {
                    self.recorder
                        .latency(rt::monotonic_ns().saturating_sub(sent_ns));
                }
                return Ok(reply);
            }
        }
    }
}

/// The controller is gone (`dead`: found dead rather than left): a dead one's stale iceoryx2
/// resources are removed first, then the hold is told (nothing happens when it is lost
/// already).
///
/// # Errors
/// [`HoldError::ControllerGone`] when the run ends on a loss.
pub fn lose(hold: &mut CommandHold, seq: u64, dead: bool) -> Result<(), HoldError> {
    if hold.is_lost() {
        return Ok(());
    }
    if dead {
        cleanup_dead_nodes();
    }
    hold.controller_lost(seq, rt::monotonic_ns(), dead)
}
