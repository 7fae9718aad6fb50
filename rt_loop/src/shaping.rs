//! Command shaping: every command leaves through here.
//!
//! * Velocity commands: each joint clamped to `|qdot_i| <= v_max_i`, then its change per cycle
//!   to `|qdot_i - qdot_prev_i| <= a_max_i dt` (so the acceleration limit holds too).
//! * Torque commands: each joint clamped to `|tau_i| <= tau_max_i`.
//! * Ramp-down (Holding, Fault, shutdown): velocity commands from the last commanded (or
//!   measured) velocity to zero with at most `hold_deceleration dt` per cycle per joint; at zero
//!   the command is a hold.
//! * A non-finite value anywhere in a requested command is never passed on: the shaper returns
//!   [`Shaped::NonFinite`] with a ramp-down command instead, and the caller latches a fault.
//!
//! Pure arithmetic on fixed-size arrays of `N` joints (6 by default, 7 for the redundant arm of
//! [`crate::redundant`]): no allocation, no panics.

use crate::config::{JOINTS, LimitsConfig};

/// A shaped command of `N` joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command<const N: usize = JOINTS> {
    /// Joint velocities, rad/s.
    Velocity([f64; N]),
    /// Joint torques, N m.
    Torque([f64; N]),
    /// Hold position (standstill).
    Hold,
}

impl<const N: usize> Command<N> {
    /// Whether every value is finite (a hold always is).
    pub fn is_finite(&self) -> bool {
        match self {
            Command::Velocity(v) | Command::Torque(v) => v.iter().all(|x| x.is_finite()),
            Command::Hold => true,
        }
    }
}

/// The outcome of [`Shaper::shape`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shaped<const N: usize = JOINTS> {
    /// The command (possibly clamped); `clamped` says whether any limit acted.
    Ok {
        /// The command to send.
        command: Command<N>,
        /// A limit changed the request.
        clamped: bool,
    },
    /// The request was non-finite; this ramp-down command goes out instead.
    NonFinite(Command<N>),
}

impl<const N: usize> Shaped<N> {
    /// The command to send.
    pub fn command(&self) -> Command<N> {
        match self {
            Shaped::Ok { command, .. } | Shaped::NonFinite(command) => *command,
        }
    }
}

/// Per-joint limits and the ramp state of `N` joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaper<const N: usize = JOINTS> {
    v_max: [f64; N],
    dv_max: [f64; N],
    tau_max: [f64; N],
    dv_hold: f64,
    /// The last commanded velocity (the ramp's start).
    prev: [f64; N],
}

impl Shaper {
    /// A shaper of the 6-joint `[limits]` for control period `dt` (s) at standstill.
    pub fn new(limits: &LimitsConfig, dt: f64) -> Self {
        Self::with_limits(
            limits.velocity.six(),
            limits.acceleration.six(),
            limits.torque.six(),
            limits.hold_deceleration,
            dt,
        )
    }
}

impl<const N: usize> Shaper<N> {
    /// A shaper of `N` joints for control period `dt` (s) at standstill: speed limits
    /// `velocity` (rad/s), acceleration limits `acceleration` (rad/s^2), torque limits `torque`
    /// (N m) and the ramp's `hold_deceleration` (rad/s^2).
    pub fn with_limits(
        velocity: [f64; N],
        acceleration: [f64; N],
        torque: [f64; N],
        hold_deceleration: f64,
        dt: f64,
    ) -> Self {
        Self {
            v_max: velocity,
            dv_max: acceleration.map(|a| a * dt),
            tau_max: torque,
            dv_hold: hold_deceleration * dt,
            prev: [0.0; N],
        }
    }

    /// The last commanded velocity.
    pub fn last_velocity(&self) -> [f64; N] {
        self.prev
    }

    /// Starts the ramp from `qdot` (for example the measured velocity after torque commands).
    /// Non-finite entries start at 0; every entry is clamped to the speed limit.
    pub fn set_velocity(&mut self, qdot: &[f64; N]) {
        for ((p, q), v) in self.prev.iter_mut().zip(qdot).zip(&self.v_max) {
            *p = if q.is_finite() { q.clamp(-*v, *v) } else { 0.0 };
        }
    }

    /// Shapes a requested command (see the module docs).
    pub fn shape(&mut self, request: &Command<N>) -> Shaped<N> {
        if !request.is_finite() {
            return Shaped::NonFinite(self.ramp_down());
        }
        match request {
            Command::Velocity(v) => {
                let mut out = [0.0; N];
                let mut clamped = false;
                for i in 0..N {
                    let want = v[i].clamp(-self.v_max[i], self.v_max[i]);
                    let lo = self.prev[i] - self.dv_max[i];
                    let hi = self.prev[i] + self.dv_max[i];
                    out[i] = want.clamp(lo, hi);
                    clamped |= out[i] != v[i];
                }
                self.prev = out;
                Shaped::Ok {
                    command: Command::Velocity(out),
                    clamped,
                }
            }
            Command::Torque(t) => {
                let mut out = [0.0; N];
                let mut clamped = false;
                for i in 0..N {
                    out[i] = t[i].clamp(-self.tau_max[i], self.tau_max[i]);
                    clamped |= out[i] != t[i];
                }
                Shaped::Ok {
                    command: Command::Torque(out),
                    clamped,
                }
            }
            Command::Hold => {
                self.prev = [0.0; N];
                Shaped::Ok {
                    command: Command::Hold,
                    clamped: false,
                }
            }
        }
    }

    /// One step of the ramp to standstill: a velocity command at most `hold_deceleration dt`
    /// closer to zero per joint, or [`Command::Hold`] once at zero.
    pub fn ramp_down(&mut self) -> Command<N> {
        if self.prev.iter().all(|v| *v == 0.0) {
            return Command::Hold;
        }
        for p in &mut self.prev {
            *p = if p.abs() <= self.dv_hold {
                0.0
            } else {
                *p - self.dv_hold.copysign(*p)
            };
        }
        Command::Velocity(self.prev)
    }

    /// Whether the ramp has reached standstill.
    pub fn at_rest(&self) -> bool {
        self.prev.iter().all(|v| *v == 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::JointValues;

    fn limits() -> LimitsConfig {
        LimitsConfig {
            velocity: JointValues::default6([1.0, 1.0, 1.0, 2.0, 2.0, 2.0]),
            acceleration: JointValues::default6([10.0; JOINTS]),
            torque: JointValues::default6([150.0, 150.0, 150.0, 28.0, 28.0, 28.0]),
            hold_deceleration: 2.0,
            ..LimitsConfig::default()
        }
    }

    #[test]
    fn velocity_and_acceleration_limits() {
        let mut s = Shaper::new(&limits(), 1e-3);
        // 10 rad/s^2 at 1 ms: 0.01 rad/s per cycle.
        let Shaped::Ok { command, clamped } = s.shape(&Command::Velocity([5.0; JOINTS])) else {
            panic!()
        };
        assert!(clamped);
        assert_eq!(command, Command::Velocity([0.01; JOINTS]));
        for _ in 0..1000 {
            s.shape(&Command::Velocity([5.0; JOINTS]));
        }
        assert_eq!(s.last_velocity(), [1.0, 1.0, 1.0, 2.0, 2.0, 2.0]);
        // Reversal: limited by the acceleration on the way down.
        let c = s.shape(&Command::Velocity([-5.0; JOINTS])).command();
        let Command::Velocity(v) = c else { panic!() };
        assert!((v[0] - 0.99).abs() < 1e-12 && (v[3] - 1.99).abs() < 1e-12);
        // Within limits: unchanged, not clamped.
        let mut s = Shaper::new(&limits(), 1e-3);
        let small = [0.005, -0.005, 0.0, 0.001, 0.0, 0.0];
        assert_eq!(
            s.shape(&Command::Velocity(small)),
            Shaped::Ok {
                command: Command::Velocity(small),
                clamped: false
            }
        );
    }

    #[test]
    fn torque_limits() {
        let mut s = Shaper::new(&limits(), 1e-3);
        let c = s.shape(&Command::Torque([200.0, -200.0, 10.0, 30.0, -30.0, 1.0]));
        assert_eq!(
            c,
            Shaped::Ok {
                command: Command::Torque([150.0, -150.0, 10.0, 28.0, -28.0, 1.0]),
                clamped: true
            }
        );
    }

    #[test]
    fn ramp_down_is_bounded_and_ends_in_hold() {
        let mut s = Shaper::new(&limits(), 1e-3);
        s.set_velocity(&[1.0, -0.5, 0.0, 2.0, f64::NAN, 9.0]);
        assert_eq!(s.last_velocity(), [1.0, -0.5, 0.0, 2.0, 0.0, 2.0]);
        let mut prev = s.last_velocity();
        let mut n = 0;
        loop {
            match s.ramp_down() {
                Command::Velocity(v) => {
                    for i in 0..JOINTS {
                        assert!((v[i] - prev[i]).abs() <= 2.0e-3 + 1e-12);
                        assert!(v[i].abs() <= prev[i].abs());
                    }
                    prev = v;
                }
                Command::Hold => break,
                Command::Torque(_) => panic!(),
            }
            n += 1;
            assert!(n < 2000);
        }
        // 2 rad/s at 2 rad/s^2: 1 s = 1000 cycles.
        assert_eq!(n, 1000);
        assert!(s.at_rest());
        assert_eq!(s.ramp_down(), Command::Hold);
    }

    #[test]
    fn non_finite_requests_never_leave() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut s = Shaper::new(&limits(), 1e-3);
            for _ in 0..50 {
                s.shape(&Command::Velocity([0.5; JOINTS]));
            }
            let before = s.last_velocity();
            let mut v = [0.1; JOINTS];
            v[3] = bad;
            let r = s.shape(&Command::Velocity(v));
            let Shaped::NonFinite(c) = r else { panic!() };
            assert!(c.is_finite());
            let Command::Velocity(out) = c else { panic!() };
            for i in 0..JOINTS {
                assert!(out[i].abs() < before[i].abs());
            }
            let mut t = [1.0; JOINTS];
            t[0] = bad;
            assert!(matches!(
                s.shape(&Command::Torque(t)),
                Shaped::NonFinite(c) if c.is_finite()
            ));
        }
    }
}
