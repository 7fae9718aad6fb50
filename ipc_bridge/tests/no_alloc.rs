//! The real-time paths of iceoryx2 0.9.3 through vcc-ipc do not allocate in steady state:
//! publishing a command ([`Publisher::publish`]: loan, write, send), receiving joint states and
//! features ([`Subscriber::receive`]: receive, copy, release), validating them, and reading the
//! clock. This is the measured reason for pinning 0.9.3 (0.10.0 allocates an `Rc` per loan).
//!
//! Counting global allocator (`assert_no_alloc`, warn mode): connections are set up and a
//! sample exchanged first (topology changes allocate), then the counter is reset and N cycles
//! run inside `assert_no_alloc`.

mod common;

use assert_no_alloc::{AllocDisabler, assert_no_alloc, reset_violation_count, violation_count};
use vcc_ipc::Topic;
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::{JointCommand, JointState, StereoFeatures};
use vcc_ipc::validate::{FeatureRules, Freshness, JointStateRules, Validator};

#[global_allocator]
static ALLOC: AllocDisabler = AllocDisabler;

const N: u64 = 20_000;

#[test]
fn publish_receive_validate_do_not_allocate() {
    let scratch = common::Scratch::new("noalloc");
    let d = &scratch.domain;
    let (node, _) = vcc_ipc::create_node(d, "ut-noalloc").expect("node");
    let cmd_t = Topic::<JointCommand>::open(&node, d).expect("commands");
    let js_t = Topic::<JointState>::open(&node, d).expect("joint states");
    let f_t = Topic::<StereoFeatures>::open(&node, d).expect("features");
    let cmd_pub = cmd_t.publisher().expect("publisher");
    let cmd_sub = cmd_t.subscriber(Some(1)).expect("subscriber");
    let js_pub = js_t.publisher().expect("publisher");
    let js_sub = js_t.subscriber(Some(2)).expect("subscriber");
    let f_pub = f_t.publisher().expect("publisher");
    let f_sub = f_t.subscriber(Some(2)).expect("subscriber");
    let lenient = Freshness::max_age(u64::MAX);
    let mut js_v = Validator::<JointState>::new(JointStateRules {
        freshness: lenient,
        ..JointStateRules::UR5
    });
    let mut f_v = Validator::<StereoFeatures>::new(FeatureRules {
        freshness: lenient,
        ..FeatureRules::REFERENCE
    });
    let mut feat = StereoFeatures::default();
    for i in 0..4 {
        feat.set_point(i, Some(([100.0, 100.0], [200.0, 200.0])));
    }

    let mut cycle = |seq: u64| {
        let now = monotonic_ns();
        js_pub
            .publish(&JointState {
                t_ns: now,
                seq,
                joints: 6,
                ..JointState::default()
            })
            .expect("publish state");
        // (A whole-value copy: capturing `feat` field by field through `..feat` makes rustc
        // 1.95 ICE, "broken MIR", on the const-length array fields.)
        let mut f = feat;
        f.t_capture_ns = now;
        f.t_publish_ns = now;
        f.seq = seq;
        f_pub.publish(&f).expect("publish features");
        let js = js_sub.receive().expect("receive").expect("state");
        js_v.accept(&js, monotonic_ns()).expect("valid state");
        let f = f_sub.receive().expect("receive").expect("features");
        f_v.accept(&f, monotonic_ns()).expect("valid features");
        f.msg.to_observation().expect("corners");
        cmd_pub
            .publish(&JointCommand {
                t_ns: monotonic_ns(),
                seq,
                cycle: seq,
                state_seq: js.msg.seq,
                mode: 2,
                joints: 6,
                ..JointCommand::default()
            })
            .expect("publish command");
        let c = cmd_sub.receive().expect("receive").expect("command");
        assert_eq!(c.msg.seq, seq);
    };
    // Warm-up: builds the connections (allocates), then steady state.
    for seq in 1..=100 {
        cycle(seq);
    }
    reset_violation_count();
    assert_no_alloc(|| {
        for seq in 101..=100 + N {
            cycle(seq);
        }
    });
    assert_eq!(
        violation_count(),
        0,
        "allocations in {N} steady-state cycles"
    );
}
