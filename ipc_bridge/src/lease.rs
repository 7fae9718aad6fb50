//! One controller per robot: the command lease.
//!
//! `JointCommand` allows several publishers (so that a restarted controller can connect while
//! another process holds a slot, [`crate::qos`]); the **lease** decides whose commands a robot
//! driver applies:
//! * every controller draws a random non-zero 64-bit **session id** at start
//!   ([`new_session_id`]) and puts it in every [`JointCommand`](crate::msgs::JointCommand) (`session`);
//! * the driver ([`CommandLease`]) grants the lease to the first valid command when none is
//!   held and binds it to that command's session **and** iceoryx2 publisher id; from then on it
//!   applies only commands with both, and echoes the holder's session in every
//!   [`crate::msgs::JointState`] (`lease_session`, 0 = free), so a controller sees whether it
//!   holds the robot;
//! * the lease ends when the holder falls silent for longer than
//!   [`LeaseConfig::timeout_ns`] (default 200 ms) or its publisher is gone (a clean stop, or a
//!   SIGKILLed controller whose node a restarting one removed); without a holder commanding,
//!   the driver holds the arm (its command timeout);
//! * a publisher that sends commands while another **active** holder commands the robot
//!   (commanded within [`LeaseConfig::active_ns`], default 50 ms) is refused and **banned**: it
//!   is never granted the lease later (a second controller started by mistake, a rogue
//!   producer waiting for its chance). A restarted controller has a new publisher id and is not
//!   banned.
//!
//! `vcc-rt` refuses to servo while another session holds the lease and exits (code 73) when
//! that lasts longer than `ipc.lease_wait_ms` (default 1 s, longer than the driver's lease
//! timeout so that a restart after a crash waits the old lease out).
//!
//! **What it protects against:** a second controller started by mistake, a controller restart
//! racing an old instance, any producer that does not hold the lease (also one that copies the
//! holder's session id: the publisher id must match too), and one that tried while the robot
//! was held. **What not:** a process of the same user can do anything iceoryx2 can do and more
//! (write the shared memory directly, remove files, kill the controller, send first after a
//! crash while the robot is free); the lease is a safety interlock against mistakes, not a
//! security boundary. See the README's "Security model".
//!
//! Nothing here allocates; [`CommandLease`] is plain data a driver checks per sample.

use crate::error::{IpcError, LeaseDenial, Result};
use crate::ports::PublisherId;

/// A random non-zero session id: from `getrandom(2)`, else `/dev/urandom`, else (never seen on
/// Linux) the clock and process id mixed. It identifies a controller instance; it is not a
/// secret (the robot echoes it).
pub fn new_session_id() -> u64 {
    let mut b = [0u8; 8];
    // SAFETY: `b` is a valid writable buffer of `b.len()` bytes; flags 0 = the urandom pool.
    #[allow(unsafe_code)]
    let n = unsafe { libc::getrandom(b.as_mut_ptr().cast(), b.len(), 0) };
    let mut id = if usize::try_from(n).ok() == Some(b.len()) {
        u64::from_ne_bytes(b)
    } else {
        use std::io::Read;
        let mut f = [0u8; 8];
        match std::fs::File::open("/dev/urandom").and_then(|mut u| u.read_exact(&mut f)) {
            Ok(()) => u64::from_ne_bytes(f),
            Err(_) => mix(crate::clock::monotonic_ns() ^ (u64::from(std::process::id()) << 32)),
        }
    };
    while id == 0 {
        id = mix(crate::clock::monotonic_ns());
    }
    id
}

/// splitmix64's finaliser.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Timing of a [`CommandLease`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LeaseConfig {
    /// The lease ends after this long without a command from the holder, ns.
    pub timeout_ns: u64,
    /// The holder counts as active (others' commands get them banned) while its last command
    /// is at most this old, ns.
    pub active_ns: u64,
}

impl LeaseConfig {
    /// 200 ms lease timeout, 50 ms active window (the sim-robot's command timeout).
    pub const DEFAULT: LeaseConfig = LeaseConfig {
        timeout_ns: 200_000_000,
        active_ns: 50_000_000,
    };
}

/// The controller that holds the lease.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LeaseHolder {
    /// Its session id.
    pub session: u64,
    /// Its iceoryx2 publisher.
    pub origin: PublisherId,
    /// When it was granted, ns `CLOCK_MONOTONIC`.
    pub since_ns: u64,
    /// Its last applied command, ns `CLOCK_MONOTONIC`.
    pub last_ns: u64,
}

/// Why a lease ended ([`CommandLease::expire`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LeaseEnd {
    /// The holder was silent for longer than the timeout.
    Silent(LeaseHolder),
    /// The holder's publisher is gone.
    PublisherGone(LeaseHolder),
}

/// Counters of a [`CommandLease`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LeaseStats {
    /// Leases granted.
    pub granted: u64,
    /// Leases ended by silence.
    pub expired: u64,
    /// Leases ended because the holder's publisher disappeared.
    pub released: u64,
    /// Commands refused because another session held the lease.
    pub denied_other_session: u64,
    /// Commands with the holder's session from another publisher.
    pub denied_other_publisher: u64,
    /// Commands of banned publishers while the lease was free.
    pub denied_banned: u64,
    /// Commands without a session id.
    pub denied_no_session: u64,
    /// Publishers banned.
    pub banned: u64,
}

impl LeaseStats {
    /// All refused commands.
    pub fn denied(&self) -> u64 {
        self.denied_other_session
            + self.denied_other_publisher
            + self.denied_banned
            + self.denied_no_session
    }
}

/// Banned publishers kept (the oldest entry is replaced when full).
pub const BANNED: usize = 16;

/// The lease of one robot, checked by its driver for every received command (module docs).
#[derive(Debug, Clone)]
pub struct CommandLease {
    cfg: LeaseConfig,
    holder: Option<LeaseHolder>,
    banned: [Option<PublisherId>; BANNED],
    next_ban: usize,
    stats: LeaseStats,
}

impl CommandLease {
    /// A free lease.
    pub fn new(cfg: LeaseConfig) -> Self {
        Self {
            cfg,
            holder: None,
            banned: [None; BANNED],
            next_ban: 0,
            stats: LeaseStats::default(),
        }
    }

    /// The holder, if any.
    pub fn holder(&self) -> Option<LeaseHolder> {
        self.holder
    }

    /// The holder's session id, 0 if the lease is free (what `JointState.lease_session` carries).
    pub fn session(&self) -> u64 {
        self.holder.map_or(0, |h| h.session)
    }

    /// The counters.
    pub fn stats(&self) -> LeaseStats {
        self.stats
    }

    /// Whether `origin` is banned.
    pub fn is_banned(&self, origin: PublisherId) -> bool {
        self.banned.contains(&Some(origin))
    }

    /// Ends the lease if its holder was silent for longer than the timeout at `now_ns`, or if
    /// `publisher_alive(holder's publisher)` says it is gone. Call once per tick, before taking
    /// that tick's commands.
    pub fn expire(
        &mut self,
        now_ns: u64,
        publisher_alive: impl FnOnce(PublisherId) -> bool,
    ) -> Option<LeaseEnd> {
        let h = self.holder?;
        let end = if now_ns.saturating_sub(h.last_ns) > self.cfg.timeout_ns {
            self.stats.expired += 1;
            LeaseEnd::Silent(h)
        } else if !publisher_alive(h.origin) {
            self.stats.released += 1;
            LeaseEnd::PublisherGone(h)
        } else {
            return None;
        };
        self.holder = None;
        Some(end)
    }

    /// Whether a command of `session` from `origin` may be applied at `now_ns`: `Ok` for the
    /// holder, and for a command that may take the free lease (it is taken by [`Self::commit`]
    /// once the command also passed validation). Refusals are counted; a publisher refused
    /// while the holder is active is banned.
    pub fn admit(&mut self, session: u64, origin: PublisherId, now_ns: u64) -> Result<()> {
        let holder = self.session();
        let deny = |stats: &mut LeaseStats, reason: LeaseDenial| {
            match reason {
                LeaseDenial::NoSession => stats.denied_no_session += 1,
                LeaseDenial::HeldByOther => stats.denied_other_session += 1,
                LeaseDenial::OtherPublisher => stats.denied_other_publisher += 1,
                LeaseDenial::Banned => stats.denied_banned += 1,
            }
            Err(IpcError::LeaseDenied {
                session,
                holder,
                reason,
            })
        };
        match self.holder {
            Some(h) if h.session == session && h.origin == origin => Ok(()),
            Some(h) => {
                let reason = if session == 0 {
                    LeaseDenial::NoSession
                } else if h.session == session {
                    LeaseDenial::OtherPublisher
                } else {
                    LeaseDenial::HeldByOther
                };
                if h.origin != origin
                    && now_ns.saturating_sub(h.last_ns) <= self.cfg.active_ns
                    && !self.is_banned(origin)
                {
                    self.ban(origin);
                }
                deny(&mut self.stats, reason)
            }
            None if session == 0 => deny(&mut self.stats, LeaseDenial::NoSession),
            None if self.is_banned(origin) => deny(&mut self.stats, LeaseDenial::Banned),
            None => Ok(()),
        }
    }

    /// Records an applied command (admitted and valid): renews the holder's lease, or grants
    /// the free lease to it. Returns the new holder when the lease was granted.
    pub fn commit(
        &mut self,
        session: u64,
        origin: PublisherId,
        now_ns: u64,
    ) -> Option<LeaseHolder> {
        let banned = self.is_banned(origin);
        match &mut self.holder {
            Some(h) if h.session == session && h.origin == origin => {
                h.last_ns = now_ns;
                None
            }
            Some(_) => None,
            None if session == 0 || banned => None,
            None => {
                let h = LeaseHolder {
                    session,
                    origin,
                    since_ns: now_ns,
                    last_ns: now_ns,
                };
                self.holder = Some(h);
                self.stats.granted += 1;
                Some(h)
            }
        }
    }

    fn ban(&mut self, origin: PublisherId) {
        if let Some(slot) = self.banned.get_mut(self.next_ban) {
            *slot = Some(origin);
        }
        self.next_ban = (self.next_ban + 1) % BANNED;
        self.stats.banned += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const A: PublisherId = PublisherId(1);
    const B: PublisherId = PublisherId(2);
    const C: PublisherId = PublisherId(3);

    fn take(l: &mut CommandLease, s: u64, o: PublisherId, t: u64) -> Result<()> {
        l.admit(s, o, t)?;
        l.commit(s, o, t);
        Ok(())
    }

    #[test]
    fn session_ids_are_non_zero_and_differ() {
        let ids: Vec<u64> = (0..64).map(|_| new_session_id()).collect();
        assert!(ids.iter().all(|i| *i != 0));
        let mut sorted = ids.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), ids.len());
    }

    #[test]
    fn first_valid_command_takes_the_lease_and_others_are_refused_and_banned() {
        let mut l = CommandLease::new(LeaseConfig::DEFAULT);
        assert_eq!(l.session(), 0);
        // Admitted but not committed (it failed validation): the lease stays free.
        assert_eq!(l.admit(7, A, 0), Ok(()));
        assert_eq!(l.session(), 0);
        take(&mut l, 7, A, MS).unwrap();
        assert_eq!(l.session(), 7);
        assert_eq!(l.stats().granted, 1);
        // Another session from another publisher while the holder is active.
        assert_eq!(
            l.admit(9, B, 2 * MS),
            Err(IpcError::LeaseDenied {
                session: 9,
                holder: 7,
                reason: LeaseDenial::HeldByOther
            })
        );
        assert!(l.is_banned(B));
        // The holder's session copied by another publisher.
        let e = l.admit(7, C, 3 * MS).unwrap_err();
        assert!(matches!(
            e,
            IpcError::LeaseDenied {
                reason: LeaseDenial::OtherPublisher,
                ..
            }
        ));
        assert_eq!(
            l.admit(0, A, 3 * MS).unwrap_err(),
            IpcError::LeaseDenied {
                session: 0,
                holder: 7,
                reason: LeaseDenial::NoSession
            }
        );
        take(&mut l, 7, A, 4 * MS).unwrap();
        let s = l.stats();
        assert_eq!(
            (
                s.denied_other_session,
                s.denied_other_publisher,
                s.denied_no_session,
                s.banned
            ),
            (1, 1, 1, 2)
        );
        assert_eq!(s.denied(), 3);
    }

    #[test]
    fn silence_ends_the_lease_and_a_banned_publisher_never_gets_it() {
        let mut l = CommandLease::new(LeaseConfig::DEFAULT);
        take(&mut l, 7, A, 0).unwrap();
        assert!(l.admit(9, B, 10 * MS).is_err()); // banned: the holder was active
        assert_eq!(l.expire(150 * MS, |_| true), None);
        let end = l.expire(201 * MS, |_| true).expect("expired");
        assert!(matches!(end, LeaseEnd::Silent(h) if h.session == 7));
        assert_eq!(l.session(), 0);
        assert_eq!(
            l.admit(9, B, 202 * MS).unwrap_err(),
            IpcError::LeaseDenied {
                session: 9,
                holder: 0,
                reason: LeaseDenial::Banned
            }
        );
        assert_eq!(l.commit(9, B, 202 * MS), None);
        // A new controller (new publisher, new session) takes it.
        take(&mut l, 11, C, 203 * MS).unwrap();
        assert_eq!(l.session(), 11);
        assert_eq!(l.stats().expired, 1);
    }

    #[test]
    fn a_publisher_refused_while_the_holder_was_silent_is_not_banned() {
        let mut l = CommandLease::new(LeaseConfig::DEFAULT);
        take(&mut l, 7, A, 0).unwrap();
        // The holder died at 0; a restarted controller sends from 60 ms on (holder inactive).
        assert!(l.admit(11, C, 60 * MS).is_err());
        assert!(!l.is_banned(C));
        assert!(l.expire(201 * MS, |_| true).is_some());
        take(&mut l, 11, C, 202 * MS).unwrap();
        assert_eq!(l.session(), 11);
    }

    #[test]
    fn a_vanished_publisher_releases_the_lease_at_once() {
        let mut l = CommandLease::new(LeaseConfig::DEFAULT);
        take(&mut l, 7, A, 0).unwrap();
        assert_eq!(l.expire(MS, |o| o == A), None);
        let end = l.expire(2 * MS, |o| o != A).expect("released");
        assert!(matches!(end, LeaseEnd::PublisherGone(h) if h.origin == A));
        assert_eq!(l.stats().released, 1);
        take(&mut l, 11, C, 3 * MS).unwrap();
        assert_eq!(l.session(), 11);
    }

    #[test]
    fn the_ban_list_is_bounded() {
        let mut l = CommandLease::new(LeaseConfig::DEFAULT);
        take(&mut l, 7, A, 0).unwrap();
        for k in 0..(BANNED as u128 + 4) {
            let _ = l.admit(9, PublisherId(100 + k), 0);
        }
        assert_eq!(l.stats().banned, BANNED as u64 + 4);
        // The oldest entries were replaced.
        assert!(!l.is_banned(PublisherId(100)));
        assert!(l.is_banned(PublisherId(100 + BANNED as u128 + 3)));
    }
}
