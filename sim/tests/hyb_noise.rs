//! LS-6b of `vcc_lsq_hyb` (docs/method.md §6.1): the near-mode pose filter (a low-pass of the
//! warm fit predicted with the law's own command) and the noise-aware progress test.
//!
//! * At the goal under 0.5 px noise the filtered preset's rms pose error is below that of the
//!   same preset without the filter (`near_gain = 1`) and below the classical law's, on the same
//!   noise (the "Done when" of issue 17 in small).
//! * Under 1.0 px noise on the parallel rig the preset stays in the near mode; with the progress
//!   test blind to noise (`stall_noise = 0`) noise alone makes it leave.

use rand::SeedableRng as _;
use rand::distr::Distribution as _;
use vcc_core::features_ls::{LsqLaw, LsqPreset, SwitchConfig};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::rigs::RigSetup;
use vcc_core::servo::{Law, Method, Twist};
use vcc_core::so3::{angle, exp, orthonormalize};
use vcc_core::vcc::VccModel;
use vcc_sim::montecarlo::{PoseBox, StudyConfig, pose_pair};
use vcc_sim::scenario::ObjectPose;

/// The parallel rig and its Monte Carlo settings (`vcc montecarlo --rig parallel --seed 1`).
fn parallel() -> (RigSetup, StudyConfig) {
    let truth = vcc_core::rigs::builtin("parallel").unwrap();
    let pb = PoseBox::of_builtin_rig("parallel").unwrap();
    (truth, StudyConfig::protocol(1000, 1, pb))
}

enum AnyLaw {
    Hyb(Box<LsqLaw>),
    Other(Box<Law>),
}

impl AnyLaw {
    fn step(&mut self, o: &StereoObservation) -> Twist {
        match self {
            AnyLaw::Hyb(l) => l.step(o),
            AnyLaw::Other(l) => l.step(o),
        }
        .unwrap_or(Twist::ZERO)
    }
}

/// Runs a law from `start` for 600 steps of 10 ms under `sigma` px of noise (seeded); returns the
/// rms position (m) and angle (deg) error over the last 300 steps.
fn run(
    truth: &RigSetup,
    mut law: AnyLaw,
    start: ObjectPose,
    goal: &ObjectPose,
    sigma: f64,
    seed: u64,
) -> (f64, f64, AnyLaw) {
    let marker = SquareMarker::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let nd = rand_distr::Normal::new(0.0, sigma).unwrap();
    let mut pose = start;
    let (mut sp, mut sa) = (0.0, 0.0);
    for k in 0..600 {
        let mut obs = StereoObservation::project(&truth.rig, &marker, &pose.p, &pose.r).unwrap();
        for px in obs.left.iter_mut().chain(obs.right.iter_mut()) {
            px.x += nd.sample(&mut rng);
            px.y += nd.sample(&mut rng);
        }
        let tw = law.step(&obs);
        if k >= 300 {
            sp += (pose.p - goal.p).norm_squared();
            sa += angle(&(pose.r * goal.r.transpose())).to_degrees().powi(2);
        }
        pose.p += tw.v * 0.01;
        pose.r = orthonormalize(&(exp(&(tw.w * 0.01)) * pose.r));
    }
    ((sp / 300.0).sqrt(), (sa / 300.0).sqrt(), law)
}

fn hyb(truth: &RigSetup, desired: &StereoObservation, f: impl Fn(&mut SwitchConfig)) -> AnyLaw {
    let mut lc = LsqPreset::Hybrid.config(5.0);
    let mut sw = lc.switch.unwrap();
    f(&mut sw);
    lc.switch = Some(sw);
    AnyLaw::Hyb(Box::new(
        LsqLaw::new(VccModel::from_setup(truth).unwrap(), lc, desired).unwrap(),
    ))
}

#[test]
fn the_near_mode_filter_lowers_the_noise_floor_below_the_classical_law() {
    let (truth, cfg) = parallel();
    let marker = SquareMarker::default();
    let (mut filt, mut raw, mut cls) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    for i in 0..8 {
        let (_, goal) = pose_pair(&truth, &cfg, i).unwrap();
        let desired = StereoObservation::project(&truth.rig, &marker, &goal.p, &goal.r).unwrap();
        let seed = 17 + i as u64;
        let add = |acc: &mut [f64; 2], (p, a, _): (f64, f64, AnyLaw)| {
            acc[0] += p * p;
            acc[1] += a * a;
        };
        add(
            &mut filt,
            run(
                &truth,
                hyb(&truth, &desired, |_| {}),
                goal,
                &goal,
                0.5,
                seed,
            ),
        );
        add(
            &mut raw,
            run(
                &truth,
                hyb(&truth, &desired, |s| s.near_gain = 1.0),
                goal,
                &goal,
                0.5,
                seed,
            ),
        );
        let classical = Method::from_name("classical")
            .unwrap()
            .build(&truth, 5.0, &desired)
            .unwrap();
        add(
            &mut cls,
            run(
                &truth,
                AnyLaw::Other(Box::new(classical)),
                goal,
                &goal,
                0.5,
                seed,
            ),
        );
    }
    let r = |a: [f64; 2]| [a[0].sqrt() * 1e3, a[1].sqrt()];
    let (filt, raw, cls) = (r(filt), r(raw), r(cls));
    println!("rms (mm, deg): filtered {filt:?}, unfiltered {raw:?}, classical {cls:?}");
    for k in 0..2 {
        assert!(
            filt[k] < 0.92 * raw[k] && filt[k] < 0.92 * cls[k],
            "filtered {filt:?}, unfiltered {raw:?}, classical {cls:?}"
        );
    }
}

/// The switch settings of session 12 (no filter, the plain progress test above 0.3).
fn session_12(s: &mut SwitchConfig) {
    s.near_gain = 1.0;
    s.stall_noise = 0.0;
    s.stall_decay = 0.0;
    s.stall_floor = 0.3;
}

#[test]
fn noise_alone_does_not_trip_the_progress_test() {
    let (truth, cfg) = parallel();
    let marker = SquareMarker::default();
    let (mut kept, mut kept_blind, mut kept_s12) = (0, 0, 0);
    let n = 6;
    for i in 0..n {
        let (_, goal) = pose_pair(&truth, &cfg, i).unwrap();
        let desired = StereoObservation::project(&truth.rig, &marker, &goal.p, &goal.r).unwrap();
        let near = |l: &AnyLaw| matches!(l, AnyLaw::Hyb(h) if h.near_mode());
        let (_, _, l) = run(
            &truth,
            hyb(&truth, &desired, |_| {}),
            goal,
            &goal,
            1.0,
            5 + i as u64,
        );
        kept += usize::from(near(&l));
        let blind = hyb(&truth, &desired, |s| s.stall_noise = 0.0);
        let (_, _, l) = run(&truth, blind, goal, &goal, 1.0, 5 + i as u64);
        kept_blind += usize::from(near(&l));
        let s12 = hyb(&truth, &desired, session_12);
        let (_, _, l) = run(&truth, s12, goal, &goal, 1.0, 5 + i as u64);
        kept_s12 += usize::from(near(&l));
    }
    println!(
        "near at the end: {kept} (preset), {kept_blind} (blind), {kept_s12} (session 12) of {n}"
    );
    assert_eq!(
        kept, n,
        "noise-aware test: near at the end in {kept} of {n}"
    );
    assert!(
        kept_s12 < n,
        "session-12 settings: near at the end in {kept_s12} of {n}"
    );
    assert!(
        kept_blind < n / 2,
        "blind test: near at the end in {kept_blind} of {n}"
    );
}
