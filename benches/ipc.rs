//! Criterion benchmarks of the iceoryx2 bridge (issue 7), one machine, iceoryx2 0.9.3 `ipc`
//! services with the project's QoS (`vcc_ipc::qos`):
//!
//! * `ipc/stereo_features_same_thread`: publish a `StereoFeatures` sample and receive it in the
//!   same thread: loan, write the payload, send, receive, copy it out, release. The CPU cost of the
//!   zero-copy path without any wake-up.
//! * `ipc/joint_command_same_thread`: the same for the controller's `JointCommand`.
//! * `ipc/stereo_features_one_way`: one-way latency from just before `publish` to just after
//!   `receive` returns the sample in another thread (its own node, busy-polling, as a real-time
//!   consumer polling each cycle would see at best), timed by `CLOCK_MONOTONIC` on both sides
//!   (`iter_custom`: the reported time per iteration is the sum of those one-way times). With two
//!   cores both threads spin, so it includes the cache-line transfer between cores but no
//!   scheduler wake-up.
//!
//! `cargo bench --bench ipc -- --warm-up-time 1 --measurement-time 3` (docs/performance.md).
//! Each run uses a domain of its own (`bench-<pid>`); the nodes remove their resources on drop.

use std::hint::black_box;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::{JointCommand, StereoFeatures};
use vcc_ipc::{Domain, Topic};

/// A bounded spin: the bench fails instead of hanging if a sample never arrives.
const TIMEOUT: Duration = Duration::from_secs(5);

fn sample_features() -> StereoFeatures {
    let mut f = StereoFeatures::default();
    let obs = vcc_core::marker::StereoObservation {
        left: [
            vcc_core::Vec2::new(300.0, 200.0),
            vcc_core::Vec2::new(340.0, 200.0),
            vcc_core::Vec2::new(340.0, 240.0),
            vcc_core::Vec2::new(300.0, 240.0),
        ],
        right: [
            vcc_core::Vec2::new(280.0, 200.0),
            vcc_core::Vec2::new(320.0, 200.0),
            vcc_core::Vec2::new(320.0, 240.0),
            vcc_core::Vec2::new(280.0, 240.0),
        ],
    };
    f.set_observation(&obs);
    f
}

fn benches(c: &mut Criterion) {
    let domain = Domain::new(&format!("bench-{}", std::process::id())).expect("domain");
    let (node, _) = vcc_ipc::create_node(&domain, "bench-ipc").expect("node");
    let features = Topic::<StereoFeatures>::open(&node, &domain).expect("features service");
    let commands = Topic::<JointCommand>::open(&node, &domain).expect("command service");

    let mut g = c.benchmark_group("ipc");
    {
        let publisher = features.publisher().expect("publisher");
        let subscriber = features.subscriber(None).expect("subscriber");
        publisher.update_connections().expect("connect");
        subscriber.update_connections().expect("connect");
        let mut f = sample_features();
        g.bench_function("stereo_features_same_thread", |b| {
            b.iter(|| {
                f.seq += 1;
                publisher.publish(black_box(&f)).expect("publish");
                let r = subscriber.receive().expect("receive").expect("a sample");
                black_box(r.msg.seq)
            })
        });
    }
    {
        let publisher = commands.publisher().expect("publisher");
        let subscriber = commands.subscriber(None).expect("subscriber");
        publisher.update_connections().expect("connect");
        subscriber.update_connections().expect("connect");
        let mut cmd = JointCommand::default();
        g.bench_function("joint_command_same_thread", |b| {
            b.iter(|| {
                cmd.seq += 1;
                publisher.publish(black_box(&cmd)).expect("publish");
                let r = subscriber.receive().expect("receive").expect("a sample");
                black_box(r.msg.seq)
            })
        });
    }
    {
        // The receiver thread: its own node, busy-polling; it stores the `seq` it got and the
        // time it got it.
        let got_seq = Arc::new(AtomicU64::new(0));
        let got_ns = Arc::new(AtomicU64::new(0));
        let ready = Arc::new(AtomicBool::new(false));
        let stop = Arc::new(AtomicBool::new(false));
        let receiver = {
            let (got_seq, got_ns, ready, stop) =
                (got_seq.clone(), got_ns.clone(), ready.clone(), stop.clone());
            let domain = domain.clone();
            std::thread::spawn(move || {
                let (node, _) = vcc_ipc::create_node(&domain, "bench-ipc-rx").expect("node");
                let topic = Topic::<StereoFeatures>::open(&node, &domain).expect("service");
                let subscriber = topic.subscriber(None).expect("subscriber");
                ready.store(true, Ordering::Release);
                while !stop.load(Ordering::Acquire) {
                    match subscriber.receive() {
                        Ok(Some(r)) => {
                            let t = monotonic_ns();
                            got_ns.store(t, Ordering::Relaxed);
                            got_seq.store(r.msg.seq, Ordering::Release);
                        }
                        Ok(None) => {
                            subscriber.update_connections().expect("connect");
                            std::hint::spin_loop();
                        }
                        Err(e) => panic!("receive: {e}"),
                    }
                }
            })
        };
        let t0 = Instant::now();
        while !ready.load(Ordering::Acquire) {
            assert!(t0.elapsed() < TIMEOUT, "the receiver thread never started");
            std::thread::yield_now();
        }
        let publisher = features.publisher().expect("publisher");
        let t0 = Instant::now();
        while features.number_of_subscribers() == 0 {
            assert!(t0.elapsed() < TIMEOUT, "the receiver never subscribed");
            std::thread::sleep(Duration::from_millis(1));
        }
        publisher.update_connections().expect("connect");
        let mut f = sample_features();
        f.seq = 1_000_000;
        g.bench_function("stereo_features_one_way", |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    f.seq += 1;
                    let sent = monotonic_ns();
                    publisher.publish(&f).expect("publish");
                    let t0 = Instant::now();
                    while got_seq.load(Ordering::Acquire) != f.seq {
                        assert!(t0.elapsed() < TIMEOUT, "sample {} never arrived", f.seq);
                        std::hint::spin_loop();
                    }
                    let received = got_ns.load(Ordering::Relaxed);
                    total += Duration::from_nanos(received.saturating_sub(sent));
                }
                total
            })
        });
        stop.store(true, Ordering::Release);
        receiver.join().expect("receiver thread");
    }
    g.finish();
}

criterion_group!(ipc, benches);
criterion_main!(ipc);
