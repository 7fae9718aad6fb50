//! A law-only parameter sweep of `vcc_lsq_hyb`'s switch (docs/method.md §6.1 LS-6b), ignored by
//! default: the Monte Carlo pairs of `vcc montecarlo --rig R --seed 1`, the kinematic loop of the
//! study (dt = 10 ms, T = 6 s, lambda = 5 1/s) without its field-of-view checks, own noise seeds
//! (`1000 + pair`). Prints the converged count (within 1 mm / 0.5 deg from some step to T), the
//! p95 final errors and the first failing pairs.
//!
//! `DT` (s, the control and frame period; T = 6 s) and `FP` (`frame_period`, s).
//!
//! `RIG=parallel CALIB=1 NOISE=0 NG=0.1 SF=0.02 cargo test --release -p vcc-sim --test hyb_sweep
//! -- --ignored --nocapture`; environment: `RIG` (o, a, tripod, parallel), `CALIB` (1: perturbed
//! rig `pair % 20`), `NOISE` (px), `N` (pairs), and the switch settings `NG` (`near_gain`), `SN`
//! (`stall_noise`), `SF` (`stall_floor`), `FR` (`stall_frames`), `SD` (`stall_decay`); unset =
//! the preset's value.
use rand::SeedableRng as _;
use rand::distr::Distribution as _;
use rayon::prelude::*;
use vcc_core::features_ls::{LsqLaw, LsqPreset};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::so3::{angle, exp, orthonormalize};
use vcc_core::vcc::VccModel;
use vcc_sim::montecarlo::{PoseBox, StudyConfig, perturbed_rig, pose_pair};

fn env(k: &str, d: f64) -> f64 {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

#[test]
#[ignore]
fn hyb_sweep() {
    let rig = std::env::var("RIG").unwrap_or_else(|_| "parallel".into());
    let truth = vcc_core::rigs::builtin(&rig).unwrap();
    let pb = PoseBox::of_builtin_rig(&rig).unwrap();
    let cfg = StudyConfig::protocol(1000, 1, pb);
    let calib = env("CALIB", 1.0) > 0.5;
    let sigma = env("NOISE", 0.0);
    let n = env("N", 1000.0) as usize;
    let dt = env("DT", 0.01);
    let steps = (6.0 / dt).round() as usize;
    let res: Vec<(usize, bool, f64, f64)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let (mut pose, goal) = pose_pair(&truth, &cfg, i).unwrap();
            let est = if calib {
                perturbed_rig(&truth, 1, i % 20)
            } else {
                truth
            };
            let marker = SquareMarker::default();
            let desired =
                StereoObservation::project(&truth.rig, &marker, &goal.p, &goal.r).unwrap();
            let mut lc = LsqPreset::Hybrid.config(5.0);
            let mut sw = lc.switch.unwrap();
            sw.near_gain = env("NG", sw.near_gain);
            sw.stall_noise = env("SN", sw.stall_noise);
            sw.stall_floor = env("SF", sw.stall_floor);
            sw.stall_frames = env("FR", sw.stall_frames as f64) as u16;
            sw.stall_decay = env("SD", sw.stall_decay);
            sw.frame_period = env("FP", sw.frame_period);
            lc.switch = Some(sw);
            let mut law = LsqLaw::new(VccModel::from_setup(&est).unwrap(), lc, &desired).unwrap();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1000 + i as u64);
            let nd = rand_distr::Normal::new(0.0, sigma.max(1e-300)).unwrap();
            let mut since: Option<usize> = None;
            let (mut pe, mut ae) = (0.0, 0.0);
            for k in 0..=steps {
                let Ok(mut obs) = StereoObservation::project(&truth.rig, &marker, &pose.p, &pose.r)
                else {
                    return (i, false, f64::NAN, f64::NAN);
                };
                if sigma > 0.0 {
                    for px in obs.left.iter_mut().chain(obs.right.iter_mut()) {
                        px.x += nd.sample(&mut rng);
                        px.y += nd.sample(&mut rng);
                    }
                }
                let tw = law.step(&obs).unwrap_or(vcc_core::servo::Twist::ZERO);
                pe = (pose.p - goal.p).norm();
                ae = angle(&(pose.r * goal.r.transpose())).to_degrees();
                if pe < 1e-3 && ae < 0.5 {
                    since.get_or_insert(k);
                } else {
                    since = None;
                }
                pose.p += tw.v * dt;
                pose.r = orthonormalize(&(exp(&(tw.w * dt)) * pose.r));
            }
            (i, since.is_some(), pe * 1e3, ae)
        })
        .collect();
    let fails: Vec<_> = res.iter().filter(|r| !r.1).collect();
    let mut pe: Vec<f64> = res.iter().map(|r| r.2).collect();
    let mut ae: Vec<f64> = res.iter().map(|r| r.3).collect();
    pe.sort_by(f64::total_cmp);
    ae.sort_by(f64::total_cmp);
    let p95 = |v: &Vec<f64>| v[((0.95 * v.len() as f64).ceil() as usize).max(1) - 1];
    println!(
        "RESULT conv {} / {n}; p95 {:.3} mm {:.3} deg",
        n - fails.len(),
        p95(&pe),
        p95(&ae)
    );
    for f in fails.iter().take(12) {
        println!("  fail pair {} {:.3} mm {:.3} deg", f.0, f.2, f.3);
    }
}
