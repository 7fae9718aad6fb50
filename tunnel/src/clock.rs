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
//! * `StereoFeatures`, `StereoImages`, `TrueCorners`: `t_publish_ns` = arrival time, `t_capture_ns` = arrival time minus the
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
    ControllerStatus, JointCommand, JointState, MarkerPose, StereoFeatures, StereoImages, Target,
    TrueCorners,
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

/// Re-stamps the `t_capture_ns`/`t_publish_ns` pair at byte offsets `cap`/`publ` of a payload of
/// `size` bytes **in place** (for [`StereoImages`], 5.5 MB: never copied); `false` if the
/// payload is not `size` bytes long.
fn restamp_pair(bytes: &mut [u8], size: usize, cap: usize, publ: usize, now_ns: u64) -> bool {
    if bytes.len() != size {
        return false;
    }
    let get = |b: &[u8], at: usize| {
        b.get(at..at + 8)
            .and_then(|s| <[u8; 8]>::try_from(s).ok())
            .map(u64::from_ne_bytes)
    };
    let (Some(c), Some(p)) = (get(bytes, cap), get(bytes, publ)) else {
        return false;
    };
    let age = p.saturating_sub(c);
    for (at, v) in [(publ, now_ns), (cap, now_ns.saturating_sub(age))] {
        if let Some(d) = bytes.get_mut(at..at + 8) {
            d.copy_from_slice(&v.to_ne_bytes());
        }
    }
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
        ServiceKind::StereoImages => restamp_pair(
            bytes,
            core::mem::size_of::<StereoImages>(),
            core::mem::offset_of!(StereoImages, t_capture_ns),
            core::mem::offset_of!(StereoImages, t_publish_ns),
            now_ns,
        ),
        ServiceKind::TrueCorners => restamp_pair(
            bytes,
            core::mem::size_of::<TrueCorners>(),
            core::mem::offset_of!(TrueCorners, t_capture_ns),
            core::mem::offset_of!(TrueCorners, t_publish_ns),
            now_ns,
        ),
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
    fn images_are_restamped_in_place_pixels_untouched() {
        let n = core::mem::size_of::<StereoImages>();
        let mut v = vec![7u8; n];
        let cap = core::mem::offset_of!(StereoImages, t_capture_ns);
        let publ = core::mem::offset_of!(StereoImages, t_publish_ns);
        v[cap..cap + 8].copy_from_slice(&1_000u64.to_ne_bytes());
        v[publ..publ + 8].copy_from_slice(&3_000u64.to_ne_bytes());
        assert!(restamp_on_arrival(
            ServiceKind::StereoImages,
            &mut v,
            50_000
        ));
        let at = |o: usize| u64::from_ne_bytes(v[o..o + 8].try_into().unwrap());
        assert_eq!((at(cap), at(publ)), (48_000, 50_000));
        let px = core::mem::offset_of!(StereoImages, left);
        assert!(v[px..].iter().all(|b| *b == 7));
        let c = TrueCorners {
            t_capture_ns: 10,
            t_publish_ns: 30,
            seq: 5,
            ..Default::default()
        };
        let mut w = bytes_of(&c);
        assert!(restamp_on_arrival(ServiceKind::TrueCorners, &mut w, 100));
        let d: TrueCorners = of(&w);
        assert_eq!((d.t_capture_ns, d.t_publish_ns, d.seq), (80, 100, 5));
        assert!(!restamp_on_arrival(ServiceKind::StereoImages, &mut w, 100));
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
