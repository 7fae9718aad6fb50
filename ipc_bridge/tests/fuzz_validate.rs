//! Fuzzing of validation: arbitrary bytes, reinterpreted as each message type (what a buggy or
//! hostile producer can put in shared memory), never panic and are either accepted, with every
//! invariant then holding, or rejected with a content error.
//!
//! Inputs per property: `VCC_FUZZ_CASES` (default 20 000); the run with 1 000 000 per property
//! is reported in ipc_bridge/README.md.

use proptest::prelude::*;
use vcc_ipc::msgs::{
    ControllerStatus, JointCommand, JointState, MAX_POINTS, MarkerPose, StereoFeatures, Target,
};
use vcc_ipc::validate::{
    FeatureRules, Freshness, JointCommandRules, JointStateRules, MarkerPoseRules, StatusRules,
    TargetRules, Validate, Validator,
};

fn cases() -> u32 {
    std::env::var("VCC_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_000)
}

/// A message with the given bytes: plain `u32`/`u64`/`f64` fields only, so any bit pattern is
/// a valid value.
fn from_bytes<M: Copy + Default>(bytes: &[u8]) -> M {
    let mut m = M::default();
    let n = core::mem::size_of::<M>().min(bytes.len());
    // SAFETY: `M` is a `#[repr(C)]` message of integers and floats without padding (checked by
    // the layout tests), so every byte pattern is a valid `M`; at most `size_of::<M>()` bytes
    // are written.
    unsafe {
        core::ptr::copy_nonoverlapping(bytes.as_ptr(), (&mut m as *mut M).cast::<u8>(), n);
    }
    m
}

/// Random fields biased towards the interesting values (counts within capacity, masks within
/// the count, in-image pixels, timestamps near `now`) with a share of everything else (any
/// count or mask, special floats, any timestamp).
fn features_strategy() -> impl Strategy<Value = StereoFeatures> {
    let coord = prop_oneof![
        60 => 0.0f64..480.0,
        2 => -5.0f64..700.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(-0.0),
        1 => any::<f64>(),
    ];
    let capture = prop_oneof![
        20 => (NOW - 210_000_000)..NOW,
        1 => any::<u64>(),
    ];
    let lag = prop_oneof![
        20 => 0u64..3_000_000,
        1 => any::<u64>(),
    ];
    (
        capture,
        lag,
        any::<u64>(),
        prop_oneof![20 => 0u32..=8, 1 => any::<u32>()],
        any::<u32>(),
        any::<bool>(),
        proptest::collection::vec(coord, 4 * MAX_POINTS),
    )
        .prop_map(|(tc, lag, seq, n, mask, any_mask, c)| {
            let within = if n >= 32 { u32::MAX } else { (1u32 << n) - 1 };
            let mut f = StereoFeatures {
                t_capture_ns: tc,
                t_publish_ns: tc.wrapping_add(lag),
                seq,
                n_points: n,
                valid_mask: if any_mask && seq % 8 == 0 {
                    mask
                } else {
                    mask & within
                },
                ..StereoFeatures::default()
            };
            for i in 0..MAX_POINTS {
                f.left[i] = [c[4 * i], c[4 * i + 1]];
                f.right[i] = [c[4 * i + 2], c[4 * i + 3]];
            }
            f
        })
}

const NOW: u64 = 10_000_000_000_000;

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 400)) {
        let now = u64::from_le_bytes(bytes[392..400].try_into().unwrap());
        for r in [
            from_bytes::<StereoFeatures>(&bytes).check(&FeatureRules::REFERENCE, now).err(),
            from_bytes::<JointState>(&bytes).check(&JointStateRules::UR5, now).err(),
            from_bytes::<JointCommand>(&bytes).check(&JointCommandRules::UR5, now).err(),
            from_bytes::<ControllerStatus>(&bytes).check(&StatusRules::DEFAULT, now).err(),
            from_bytes::<Target>(&bytes).check(&TargetRules::REFERENCE, now).err(),
            from_bytes::<MarkerPose>(&bytes).check(&MarkerPoseRules::DEFAULT, now).err(),
        ]
        .into_iter()
        .flatten()
        {
            prop_assert!(r.is_content_error(), "{r:?}");
            prop_assert!(!r.to_string().is_empty());
        }
    }

    /// The stereo consistency check on arbitrary pixels inside the images (rig O, and rig O
    /// with strong lens distortion) never panics, and rejects only as a stereo mismatch or an
    /// unusable (not undistortable) pixel.
    #[test]
    fn stereo_check_of_arbitrary_pixels(
        px in proptest::collection::vec(0.0f64..1.0, 16),
        n in 1u32..=8,
        distorted in any::<bool>(),
    ) {
        use vcc_ipc::reject::RejectCause;
        let mut rig = vcc_core::rigs::rig_o().unwrap().rig;
        if distorted {
            for cam in [&mut rig.left, &mut rig.right] {
                cam.distortion = vcc_core::camera::Distortion {
                    k1: -0.35,
                    k2: 0.12,
                    p1: 0.001,
                    p2: -0.002,
                    k3: -0.02,
                };
            }
        }
        let rules = FeatureRules::for_rig(&rig);
        let mut f = StereoFeatures {
            t_capture_ns: NOW - 1_000_000,
            t_publish_ns: NOW,
            seq: 1,
            ..StereoFeatures::default()
        };
        for i in 0..n as usize {
            let k = 4 * (i % 4);
            let p = |j: usize, size: f64| px[(k + j + i) % 16] * size;
            f.set_point(i, Some(([p(0, 640.0), p(1, 480.0)], [p(2, 640.0), p(3, 480.0)])));
        }
        match f.check(&rules, NOW) {
            Ok(()) => {}
            Err(e) => {
                let c = RejectCause::of(&e);
                prop_assert!(
                    c == RejectCause::StereoMismatch || c == RejectCause::Unusable,
                    "{e:?}"
                );
                prop_assert!(e.is_content_error());
            }
        }
    }

    #[test]
    fn accepted_features_satisfy_every_invariant(f in features_strategy()) {
        let rules = FeatureRules::REFERENCE;
        let mut v = Validator::<StereoFeatures>::new(rules);
        match v.accept_from(&f, None, NOW) {
            Ok(a) => {
                prop_assert!(f.n_points as usize <= MAX_POINTS);
                prop_assert_eq!(f.valid_mask >> f.n_points, 0);
                for i in 0..MAX_POINTS {
                    if let Some((l, r)) = f.point(i) {
                        for p in [l, r] {
                            prop_assert!(p[0].is_finite() && p[1].is_finite());
                            prop_assert!((0.0..=640.0).contains(&p[0]));
                            prop_assert!((0.0..=480.0).contains(&p[1]));
                        }
                    }
                }
                prop_assert!(f.t_capture_ns <= f.t_publish_ns);
                prop_assert!(f.t_publish_ns <= NOW + Freshness::DEFAULT_FUTURE_NS);
                prop_assert!(NOW - f.t_capture_ns <= FeatureRules::DEFAULT_MAX_AGE_NS);
                prop_assert_eq!(a.missed, 0);
                // The same sample again is a duplicate.
                prop_assert_eq!(
                    v.accept_from(&f, None, NOW).map_err(|e| e.kind()),
                    Err("DuplicateSequence")
                );
            }
            Err(e) => prop_assert!(e.is_content_error(), "{e:?}"),
        }
    }
}

/// The generator reaches both outcomes and every feature error variant (so the properties
/// above are not vacuous); prints the distribution (`--nocapture`).
#[test]
fn generated_inputs_cover_acceptance_and_every_feature_error() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    use std::collections::BTreeMap;
    let n = cases();
    let strategy = features_strategy();
    let mut runner = TestRunner::deterministic();
    let mut by_kind: BTreeMap<&'static str, u32> = BTreeMap::new();
    for _ in 0..n {
        let f = strategy.new_tree(&mut runner).unwrap().current();
        let k = match f.check(&FeatureRules::REFERENCE, NOW) {
            Ok(()) => "accepted",
            Err(e) => e.kind(),
        };
        *by_kind.entry(k).or_default() += 1;
    }
    println!("{n} generated StereoFeatures: {by_kind:?}");
    for k in [
        "accepted",
        "NonFinite",
        "PointCountExceedsCapacity",
        "ValidityMaskOutOfRange",
        "PixelOutsideImage",
        "TimestampInFuture",
        "Stale",
        "PublishedBeforeCapture",
    ] {
        assert!(
            by_kind.get(k).copied().unwrap_or(0) > 0,
            "{k} never produced: {by_kind:?}"
        );
    }
}
