//! Capture times across the tunnel.
//!
//! Every vcc message is stamped with `CLOCK_MONOTONIC` of the host that produced it
//! ([`vcc_ipc::clock`]), and the controller's age checks compare those stamps with its own
//! `CLOCK_MONOTONIC`. On one machine the clock is shared and the stamps pass through unchanged
//! ([`ClockMode::Shared`]). Between two machines `CLOCK_MONOTONIC` counts from each one's boot:
//! the stamps are not comparable, and chrony or PTP do not change that (they discipline
//! `CLOCK_REALTIME`; they only slew the monotonic clock's rate). So across hosts the receiving
//! end re-stamps every sample on arrival in its own clock ([`ClockMode::Arrival`]):
//!
//! * `StereoFeatures`: `t_publish_ns` = arrival time, `t_capture_ns` = arrival time minus the
//!   producer's own capture-to-publish age (`t_publish_ns - t_capture_ns` as the producer
//!   stamped it, a difference on one clock and therefore valid). The controller's feature age
//!   is then the producer's pipeline age plus the local delivery; the network transit is not in
//!   it (measure it with `vcc-tunnel bench`; on loopback it is the p50/p99 in the README).
//! * Every other message (`t_ns`): `t_ns` = arrival time.
//!
//! Sequence numbers are never changed: loss stays visible as `seq` gaps.

use serde::Deserialize;
use vcc_ipc::ServiceKind;
use vcc_ipc::msgs::{
    ControllerStatus, JointCommand, JointState, MarkerPose, StereoFeatures, Target,
};

/// How the receiving end treats the producer's time stamps (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClockMode {
    /// One machine (or clocks the user guarantees comparable): stamps unchanged.
    #[default]
    Shared,
    /// Two machines: re-stamped on arrival in the receiving host's `CLOCK_MONOTONIC`.
    Arrival,
}

/// Reads an `M` from `bytes` (exactly its size), lets `f` change it and writes it back;
/// `false` if the size does not match.
fn edit<M: Copy>(bytes: &mut [u8], f: impl FnOnce(&mut M)) -> bool {
    if bytes.len() != core::mem::size_of::<M>() {
        return false;
    }
    // SAFETY: `bytes` holds exactly size_of::<M>() initialised bytes; every vcc message is
    // `#[repr(C)]` of integers and floats only, so any bit pattern is a valid value; unaligned
    // access is used, so the buffer's alignment does not matter.
    let mut m = unsafe { core::ptr::read_unaligned(bytes.as_ptr().cast::<M>()) };
    f(&mut m);
    // SAFETY: as above, the buffer is size_of::<M>() bytes long and writable.
    unsafe { core::ptr::write_unaligned(bytes.as_mut_ptr().cast::<M>(), m) };
    true
}

/// Re-stamps the payload `bytes` of one `kind` sample for arrival at `now_ns` (module docs).
/// `false` (bytes untouched) if the payload is not the size of `kind`'s message.
pub fn restamp_on_arrival(kind: ServiceKind, bytes: &mut [u8], now_ns: u64) -> bool {
    match kind {
        ServiceKind::StereoFeatures => edit::<StereoFeatures>(bytes, |m| {
            let age = m.t_publish_ns.saturating_sub(m.t_capture_ns);
            m.t_publish_ns = now_ns;
            m.t_capture_ns = now_ns.saturating_sub(age);
        }),
        ServiceKind::JointState => edit::<JointState>(bytes, |m| m.t_ns = now_ns),
        ServiceKind::JointCommand => edit::<JointCommand>(bytes, |m| m.t_ns = now_ns),
        ServiceKind::ControllerStatus => edit::<ControllerStatus>(bytes, |m| m.t_ns = now_ns),
        ServiceKind::Target => edit::<Target>(bytes, |m| m.t_ns = now_ns),
        ServiceKind::MarkerPose => edit::<MarkerPose>(bytes, |m| m.t_ns = now_ns),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bytes_of<M: Copy>(m: &M) -> Vec<u8> {
        let mut v = vec![0u8; core::mem::size_of::<M>()];
        // SAFETY: v has exactly the size of M.
        unsafe { core::ptr::write_unaligned(v.as_mut_ptr().cast::<M>(), *m) };
        v
    }

    fn of<M: Copy>(v: &[u8]) -> M {
        // SAFETY: test buffers are made by bytes_of::<M>.
        unsafe { core::ptr::read_unaligned(v.as_ptr().cast::<M>()) }
    }

    #[test]
    fn features_keep_the_producers_age_and_everything_else() {
        let f = StereoFeatures {
            t_capture_ns: 1_000,
            t_publish_ns: 4_500,
            seq: 77,
            frame_id: 80,
            n_points: 4,
            valid_mask: 0b1011,
            ..Default::default()
        };
        let mut v = bytes_of(&f);
        assert!(restamp_on_arrival(
            ServiceKind::StereoFeatures,
            &mut v,
            9_000_000
        ));
        let g: StereoFeatures = of(&v);
        assert_eq!(g.t_publish_ns, 9_000_000);
        assert_eq!(g.t_capture_ns, 9_000_000 - 3_500);
        assert_eq!(
            (g.seq, g.frame_id, g.n_points, g.valid_mask),
            (77, 80, 4, 0b1011)
        );
        assert_eq!(g.left, f.left);
    }

    #[test]
    fn other_messages_get_the_arrival_time_and_wrong_sizes_are_left_alone() {
        let s = ControllerStatus {
            t_ns: 5,
            seq: 3,
            cycles: 1234,
            ..Default::default()
        };
        let mut v = bytes_of(&s);
        assert!(restamp_on_arrival(
            ServiceKind::ControllerStatus,
            &mut v,
            42
        ));
        let t: ControllerStatus = of(&v);
        assert_eq!((t.t_ns, t.seq, t.cycles), (42, 3, 1234));
        let mut short = vec![1u8; 7];
        assert!(!restamp_on_arrival(ServiceKind::Target, &mut short, 42));
        assert_eq!(short, vec![1u8; 7]);
    }
}
