//! Criterion benchmarks of the controller stages and whole steps (issue 7):
//!
//! * `vcc_features`: the composite features of a marker observation (shared by every VCC law);
//! * `vcc_twist/<preset>`: the twist from the composite features, per VCC preset;
//! * `vcc_step/<preset>`: the whole VCC kinematic step, observation -> twist;
//! * `classical_step/<variant>`: the whole classical 16x6 pseudo-inverse step (mean, current,
//!   desired `L_hat`);
//! * `classical_stages/*`: its stages: triangulation, the 16x6 stack, the SVD pseudo-inverse solve;
//! * `j_img/*`: `J_img = blockdiag(J_X(p_o), J_w)` built (triangulation of o and the checked
//!   `J_X`) and solved (two 3x3 LU), and `cond3`;
//! * `ur5/*`: forward kinematics, the geometric Jacobian, RNEA, the regressor (with and without
//!   friction), the mass matrix and the forward dynamics of the plant;
//! * `smc_step/*`: the whole adaptive sliding-mode step (torque output, regressor with friction
//!   included) from composite features and joint state, and from the marker pixels;
//! * `smc_stages/*`: its visual measurement, the guarded factorisation of `J_s`, `cond(J(q))`,
//!   and the kinematic joint-velocity law for comparison.
//!
//! Inputs (`vcc_sim::bench_inputs`, shared with `vcc bench`) cycle through 64 random valid
//! observations of rig O's Monte Carlo box (docs/method.md §9), 64 random joint states, and 64 valid
//! joint states of a UR5 carrying the marker in rig O. Before timing, every routine is run 1,000 times under a counting
//! global allocator and the bench stops if any of them allocates.
//!
//! `cargo bench --bench core -- --warm-up-time 1 --measurement-time 3` (docs/performance.md).

use std::alloc::{GlobalAlloc, Layout, System};
use std::f64::consts::PI;
use std::hint::black_box;
use std::sync::atomic::{AtomicU64, Ordering};

use criterion::{Criterion, criterion_group, criterion_main};
use vcc_core::Vec6;
use vcc_core::control::{KinematicLaw, SmcInputs as SmcStepInputs};
use vcc_core::ibvs::{self, LhatVariant};
use vcc_core::linalg::{cond3, solve_block_diag};
use vcc_core::marker::StereoObservation;
use vcc_core::rigs::RigSetup;
use vcc_core::robot::{Chain, Gravity};
use vcc_core::servo::{Method, PINV_THRESHOLD, VccLaw, VccPreset};
use vcc_core::vcc::{MarkerFeatures, VccModel};

/// Counts every allocation of the bench process (the timing itself is not affected: the stages
/// benched here make none).
struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards every call unchanged to the system allocator, which upholds the GlobalAlloc
// contract; the counter is a relaxed atomic and touches no allocator state.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's layout contract is passed through unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `System` with `layout` (every allocation goes there).
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: as in `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: `ptr`/`layout` come from `System` and the caller guarantees `new_size`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs `f` 1,000 times and panics if it allocated.
fn assert_allocation_free(name: &str, mut f: impl FnMut(usize)) {
    f(0);
    let before = ALLOCS.load(Ordering::Relaxed);
    for k in 0..1000 {
        f(black_box(k));
    }
    let n = ALLOCS.load(Ordering::Relaxed) - before;
    assert_eq!(n, 0, "{name}: {n} allocations in 1,000 calls");
}

use vcc_sim::bench_inputs as inputs;

const N_INPUTS: usize = 64;

struct Fixture {
    setup: RigSetup,
    model: VccModel,
    desired: StereoObservation,
    obs: Vec<StereoObservation>,
    features: Vec<MarkerFeatures>,
    chain: Chain,
    /// `(q, qdot, qdot_r, qddot_r)`.
    joints: Vec<[Vec6; 4]>,
    smc: inputs::SmcInputs,
}

fn fixture() -> Fixture {
    let kin = inputs::kinematic(N_INPUTS, 7).expect("kinematic inputs");
    let model = VccModel::from_setup(&kin.setup).expect("VCC model of rig O");
    let features = kin
        .obs
        .iter()
        .map(|o| model.marker_features(o).expect("features"))
        .collect();
    let joints = (0..N_INPUTS as u64)
        .map(|k| {
            let v = |what: u64, lo: f64, hi: f64| {
                Vec6::from_fn(|j, _| inputs::uniform(11, what, 8 * k + j as u64, lo, hi))
            };
            [
                v(1, -PI, PI),
                v(2, -1.0, 1.0),
                v(3, -1.0, 1.0),
                v(4, -5.0, 5.0),
            ]
        })
        .collect();
    Fixture {
        setup: kin.setup,
        model,
        desired: kin.desired,
        obs: kin.obs,
        features,
        chain: Chain::ur5(),
        joints,
        smc: inputs::smc(N_INPUTS, 7).expect("sliding-mode inputs"),
    }
}

fn vcc(c: &mut Criterion, fx: &Fixture) {
    let m = &fx.model;
    assert_allocation_free("vcc_features", |k| {
        black_box(m.marker_features(&fx.obs[k % N_INPUTS]).ok());
    });
    c.bench_function("vcc_features", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            m.marker_features(black_box(&fx.obs[k % N_INPUTS]))
        });
    });
    let mut twist = c.benchmark_group("vcc_twist");
    for p in VccPreset::ALL {
        let mut law = VccLaw::new(*m, p.config(5.0), &fx.desired).expect("VCC law");
        assert_allocation_free(p.name(), |k| {
            black_box(law.step_features(&fx.features[k % N_INPUTS]).ok());
        });
        twist.bench_function(p.name(), |b| {
            let mut k = 0;
            b.iter(|| {
                k += 1;
                law.step_features(black_box(&fx.features[k % N_INPUTS]))
            });
        });
    }
    twist.finish();
    let mut step = c.benchmark_group("vcc_step");
    for p in VccPreset::ALL {
        let mut law = Method::Vcc(p)
            .build(&fx.setup, 5.0, &fx.desired)
            .expect("VCC law");
        assert_allocation_free(p.name(), |k| {
            black_box(law.step(&fx.obs[k % N_INPUTS]).ok());
        });
        step.bench_function(p.name(), |b| {
            let mut k = 0;
            b.iter(|| {
                k += 1;
                law.step(black_box(&fx.obs[k % N_INPUTS]))
            });
        });
    }
    step.finish();
}

fn classical(c: &mut Criterion, fx: &Fixture) {
    let mut step = c.benchmark_group("classical_step");
    for v in [
        LhatVariant::Mean,
        LhatVariant::Current,
        LhatVariant::Desired,
    ] {
        let method = Method::Classical(v);
        let mut law = method
            .build(&fx.setup, 5.0, &fx.desired)
            .expect("classical law");
        assert_allocation_free(method.name(), |k| {
            black_box(law.step(&fx.obs[k % N_INPUTS]).ok());
        });
        step.bench_function(method.name(), |b| {
            let mut k = 0;
            b.iter(|| {
                k += 1;
                law.step(black_box(&fx.obs[k % N_INPUTS]))
            });
        });
    }
    step.finish();

    // Rig O has no lens distortion: the measured pixels are the ideal ones.
    let rig = &fx.setup.rig;
    let tri: Vec<_> = fx
        .obs
        .iter()
        .map(|o| ibvs::triangulate_corners(rig, &o.left, &o.right).expect("triangulation"))
        .collect();
    let stacks: Vec<_> = tri
        .iter()
        .map(|(p, o)| ibvs::stack::<4, 16>(rig, p, o).expect("stack"))
        .collect();
    let errors: Vec<_> = fx
        .obs
        .iter()
        .map(|o| {
            ibvs::feature_vector::<4, 16>(&o.left, &o.right)
                - ibvs::feature_vector::<4, 16>(&fx.desired.left, &fx.desired.right)
        })
        .collect();
    let mut g = c.benchmark_group("classical_stages");
    g.bench_function("triangulate_corners", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            let o = black_box(&fx.obs[k % N_INPUTS]);
            ibvs::triangulate_corners::<4>(rig, &o.left, &o.right)
        });
    });
    g.bench_function("stack_16x6", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            let (p, o) = black_box(&tri[k % N_INPUTS]);
            ibvs::stack::<4, 16>(rig, p, o)
        });
    });
    assert_allocation_free("pinv_solve", |k| {
        let i = k % N_INPUTS;
        black_box(ibvs::pinv_solve(&stacks[i], &errors[i], PINV_THRESHOLD).ok());
    });
    g.bench_function("pinv_solve_16x6", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            let i = k % N_INPUTS;
            ibvs::pinv_solve(black_box(&stacks[i]), black_box(&errors[i]), PINV_THRESHOLD)
        });
    });
    g.finish();
}

fn j_img(c: &mut Criterion, fx: &Fixture) {
    let m = &fx.model;
    let j_w = m
        .j_w(vcc_core::vcc::JwOption::PaperPrintedJw)
        .unwrap_or_else(|_| vcc_core::Mat3::identity());
    let built: Vec<_> = fx
        .features
        .iter()
        .map(|f| {
            let p = m.triangulate(&f.centre).expect("p_o");
            m.jacobian_checked(&p).expect("J_X").0
        })
        .collect();
    let rhs: Vec<Vec6> = fx
        .features
        .iter()
        .map(|f| {
            let e = f.centre - fx.features[0].centre;
            Vec6::new(e.x, e.y, e.z, 0.01, -0.02, 0.03)
        })
        .collect();
    assert_allocation_free("j_img", |k| {
        let i = k % N_INPUTS;
        let f = &fx.features[i];
        black_box(
            m.triangulate(&f.centre)
                .and_then(|p| m.jacobian_checked(&p))
                .ok(),
        );
        black_box(solve_block_diag(&built[i], &j_w, &rhs[i]).ok());
    });
    let mut g = c.benchmark_group("j_img");
    g.bench_function("build", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            let f = black_box(&fx.features[k % N_INPUTS]);
            m.triangulate(&f.centre)
                .and_then(|p| m.jacobian_checked(&p))
        });
    });
    g.bench_function("solve_block_diag", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            let i = k % N_INPUTS;
            solve_block_diag(black_box(&built[i]), &j_w, black_box(&rhs[i]))
        });
    });
    g.bench_function("cond3", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            cond3(black_box(&built[k % N_INPUTS]))
        });
    });
    g.finish();
}

fn ur5(c: &mut Criterion, fx: &Fixture) {
    let ch = &fx.chain;
    let js = &fx.joints;
    assert_allocation_free("ur5", |k| {
        let [q, qd, qdr, qddr] = &js[k % N_INPUTS];
        black_box(ch.forward_kinematics(q).ok());
        black_box(ch.jacobian(q).ok());
        black_box(ch.rnea(q, qd, qddr, Gravity::On).ok());
        black_box(ch.regressor(q, qd, qdr, qddr).ok());
        black_box(ch.regressor_friction(q, qd, qdr, qddr).ok());
        black_box(ch.mass_matrix(q).ok());
        black_box(ch.forward_dynamics(q, qd, qddr).ok());
    });
    let mut g = c.benchmark_group("ur5");
    macro_rules! bench {
        ($name:literal, |$q:ident, $qd:ident, $qdr:ident, $qddr:ident| $e:expr) => {
            g.bench_function($name, |b| {
                let mut k = 0;
                b.iter(|| {
                    k += 1;
                    let [$q, $qd, $qdr, $qddr] = black_box(&js[k % N_INPUTS]);
                    let _ = ($q, $qd, $qdr, $qddr);
                    $e
                });
            });
        };
    }
    bench!("forward_kinematics", |q, _qd, _qdr, _qddr| ch
        .forward_kinematics(q));
    bench!("jacobian", |q, _qd, _qdr, _qddr| ch.jacobian(q));
    bench!("rnea", |q, qd, _qdr, qddr| ch.rnea(
        q,
        qd,
        qddr,
        Gravity::On
    ));
    bench!("regressor", |q, qd, qdr, qddr| ch
        .regressor(q, qd, qdr, qddr));
    bench!("regressor_friction", |q, qd, qdr, qddr| ch
        .regressor_friction(q, qd, qdr, qddr));
    bench!("mass_matrix", |q, _qd, _qdr, _qddr| ch.mass_matrix(q));
    bench!("forward_dynamics", |q, qd, _qdr, tau| ch
        .forward_dynamics(q, qd, tau));
    g.finish();
}

fn smc(c: &mut Criterion, fx: &Fixture) {
    let sm = &fx.smc;
    let n = sm.samples.len();
    let mut g = c.benchmark_group("smc_step");
    for from_pixels in [false, true] {
        let mut ctrl = sm.controller;
        let mut tick = 0u64;
        let mut step = |k: usize| {
            tick += 1;
            let s = &sm.samples[k % n];
            let f = if from_pixels {
                sm.model.marker_features(&s.obs)?
            } else {
                s.features
            };
            ctrl.step(&SmcStepInputs {
                features: &f,
                q: s.q,
                qdot: s.qdot,
                reference: &sm.reference,
                t: tick as f64 * inputs::DT,
                dt: inputs::DT,
            })
        };
        let name = if from_pixels {
            "from_pixels"
        } else {
            "from_features"
        };
        assert_allocation_free(name, |k| {
            black_box(step(k).ok());
        });
        g.bench_function(name, |b| {
            let mut k = 0;
            b.iter(|| {
                k += 1;
                step(black_box(k))
            });
        });
    }
    g.finish();
    let chain = sm.controller.chain();
    let p_o: Vec<_> = sm
        .samples
        .iter()
        .map(|s| {
            chain
                .measure(&s.features, &sm.reference)
                .expect("measure")
                .p_o
        })
        .collect();
    let mut kin = KinematicLaw::new(*chain, Vec6::repeat(4.0), fx.chain.limits().speed)
        .expect("joint-velocity law");
    assert_allocation_free("smc_stages", |k| {
        let s = &sm.samples[k % n];
        black_box(chain.measure(&s.features, &sm.reference).ok());
        black_box(chain.factor(&s.q, &p_o[k % n]).ok());
        black_box(kin.step(&s.features, &s.q, &sm.reference).ok());
    });
    let mut g = c.benchmark_group("smc_stages");
    g.bench_function("measure", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            chain.measure(black_box(&sm.samples[k % n].features), &sm.reference)
        });
    });
    g.bench_function("factor_js", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            let i = k % n;
            chain.factor(black_box(&sm.samples[i].q), black_box(&p_o[i]))
        });
    });
    g.bench_function("cond_jacobian", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            fx.chain.jacobian_cond(black_box(&sm.samples[k % n].q))
        });
    });
    g.bench_function("joint_velocity_law", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            let s = black_box(&sm.samples[k % n]);
            kin.step(&s.features, &s.q, &sm.reference)
        });
    });
    g.finish();
}

// The iceoryx2 StereoFeatures publish-to-receive latency (issue 5) joins here once the bridge
// exists.

fn benches(c: &mut Criterion) {
    let fx = fixture();
    vcc(c, &fx);
    classical(c, &fx);
    j_img(c, &fx);
    ur5(c, &fx);
    smc(c, &fx);
}

criterion_group!(core, benches);
criterion_main!(core);
