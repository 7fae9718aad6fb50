//! Services, ports and domains within one process: round trip, history for late joiners, one
//! publisher per input service (four for joint commands), verification of a service created
//! with other settings, an empty management segment, version mismatch, domain isolation and
//! validation of names.

mod common;

use common::Scratch;
use iceoryx2::prelude::*;
use vcc_ipc::msgs::{JointCommand, JointState, StereoFeatures};
use vcc_ipc::{Domain, IpcError, Topic};

#[test]
fn round_trip_copies_every_field() {
    let d_s = Scratch::new("rt");
    let d = &d_s.domain;
    let (node, report) = vcc_ipc::create_node(d, "ut-rt").expect("node");
    assert_eq!(report.failed, 0);
    let t = Topic::<JointState>::open(&node, d).expect("service");
    let p = t.publisher().expect("publisher");
    let s = t.subscriber(None).expect("subscriber");
    assert_eq!(s.buffer_size(), 16);
    assert_eq!(
        (t.number_of_publishers(), t.number_of_subscribers()),
        (1, 1)
    );
    let mut m = JointState {
        t_ns: 42,
        seq: 7,
        last_command_seq: 3,
        mode: 2,
        joints: 6,
        ..JointState::default()
    };
    for i in 0..6 {
        m.q[i] = i as f64 * 0.5 - 1.0;
        m.qdot[i] = -(i as f64) / 3.0;
        m.tau[i] = f64::from(i as u32).powi(3);
    }
    assert_eq!(p.publish(&m).expect("publish"), 1);
    let r = s.receive().expect("receive").expect("a sample");
    assert_eq!(r.msg, m);
    assert!(s.receive().expect("receive").is_none());
    // receive_latest drains and keeps the newest.
    for k in 10..15 {
        p.publish(&JointState { seq: k, ..m }).expect("publish");
    }
    let (latest, skipped) = s.receive_latest().expect("receive").expect("samples");
    assert_eq!((latest.msg.seq, skipped), (14, 4));
    assert_eq!(latest.origin, r.origin);
}

#[test]
fn late_subscriber_gets_the_last_sample_and_commands_have_no_history() {
    let d_s = Scratch::new("hist");
    let d = &d_s.domain;
    let (node, _) = vcc_ipc::create_node(d, "ut-hist").expect("node");
    let t = Topic::<StereoFeatures>::open(&node, d).expect("service");
    let p = t.publisher().expect("publisher");
    for seq in 1..=3 {
        p.publish(&StereoFeatures {
            seq,
            ..StereoFeatures::default()
        })
        .expect("publish");
    }
    let late = t.subscriber(None).expect("subscriber");
    // History is delivered by the publisher when it sees the new subscriber.
    p.update_connections().expect("update");
    let r = late.receive().expect("receive").expect("history sample");
    assert_eq!(r.msg.seq, 3);

    let c = Topic::<JointCommand>::open(&node, d).expect("commands");
    let cp = c.publisher().expect("publisher");
    cp.publish(&JointCommand::default()).expect("publish");
    let cs = c.subscriber(None).expect("subscriber");
    cp.update_connections().expect("update");
    assert!(
        cs.receive().expect("receive").is_none(),
        "a starting driver must not see old commands"
    );
}

#[test]
fn a_second_publisher_is_refused() {
    let d_s = Scratch::new("onepub");
    let d = &d_s.domain;
    let (node, _) = vcc_ipc::create_node(d, "ut-onepub").expect("node");
    let t = Topic::<StereoFeatures>::open(&node, d).expect("service");
    let _p = t.publisher().expect("first publisher");
    let e = t.publisher().expect_err("second publisher");
    assert_eq!(e.kind(), "PublisherCreate", "{e}");
}

/// Joint commands take four publishers (a restarted controller connects while another holds a
/// slot; the lease decides whose commands count), and no fifth.
#[test]
fn joint_commands_take_four_publishers() {
    let d_s = Scratch::new("fourpub");
    let d = &d_s.domain;
    let (node, _) = vcc_ipc::create_node(d, "ut-fourpub").expect("node");
    let t = Topic::<JointCommand>::open(&node, d).expect("service");
    let ps: Vec<_> = (0..4).map(|_| t.publisher().expect("publisher")).collect();
    assert_eq!(t.number_of_publishers(), 4);
    let e = t.publisher().expect_err("fifth publisher");
    assert_eq!(e.kind(), "PublisherCreate", "{e}");
    drop(ps);
}

/// A service that another process created first with other settings is refused, naming the
/// service and the setting: here `max_publishers = 4` on the feature service, which iceoryx2
/// alone accepts (an opener's settings are minimums).
#[test]
fn a_service_created_with_other_settings_is_refused() {
    let d_s = Scratch::new("squat");
    let d = &d_s.domain;
    let (node, _) = vcc_ipc::create_node(d, "ut-squat").expect("node");
    let q = vcc_ipc::Qos::of(vcc_ipc::ServiceKind::StereoFeatures);
    let squat = |name: &str, pubs: usize, history: usize| {
        node.service_builder(
            &d.service_name(vcc_ipc::ServiceKind::StereoFeatures)
                .unwrap(),
        )
        .publish_subscribe::<StereoFeatures>()
        .enable_safe_overflow(q.safe_overflow)
        .history_size(history)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
        .max_publishers(pubs)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .create()
        .unwrap_or_else(|e| panic!("{name}: {e:?}"))
    };
    let s = squat("publishers", 4, q.history_size);
    let e = Topic::<StereoFeatures>::open(&node, d).expect_err("a squatted service");
    assert_eq!(
        e,
        IpcError::QosMismatch {
            service: vcc_ipc::ServiceKind::StereoFeatures,
            field: "max_publishers",
            expected: 1,
            found: 4
        }
    );
    let text = e.to_string();
    assert!(
        text.contains("camera/stereo_features") && text.contains("max_publishers = 4"),
        "{text}"
    );
    drop(s);
    let s = squat("history", 1, 3);
    let e = Topic::<StereoFeatures>::open(&node, d).expect_err("a squatted service");
    assert!(
        matches!(
            e,
            IpcError::QosMismatch {
                field: "history_size",
                expected: 1,
                found: 3,
                ..
            }
        ),
        "{e:?}"
    );
    drop(s);
    // Created with the definition's settings, it opens.
    Topic::<StereoFeatures>::open(&node, d).expect("the service as defined");
}

/// An empty file under the domain's management-segment name (iceoryx2 would wait on it forever)
/// makes node creation fail at once, naming the file.
#[test]
fn an_empty_management_segment_is_reported_not_waited_on() {
    let d_s = Scratch::new("emptymgmt");
    let d = &d_s.domain;
    let prefix = Domain::file_prefix_of(d.name()).expect("prefix");
    let path =
        format!("/dev/shm/{prefix}9204dd183d1c4d8e1ff592a30766ffa6765aa8b5_node.0_9_3.global_mgmt");
    std::fs::write(&path, b"").expect("create the empty file");
    let t0 = std::time::Instant::now();
    let e = vcc_ipc::create_node(d, "ut-emptymgmt").expect_err("an empty segment");
    let took = t0.elapsed();
    let _ = std::fs::remove_file(&path);
    assert!(
        matches!(
            e,
            IpcError::UnusableFile {
                problem: vcc_ipc::error::FileProblem::Empty,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains(&path), "{e}");
    println!("reported after {took:?}");
}

#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.StereoFeatures.v2")]
struct FeaturesV2 {
    seq: u64,
}

#[test]
fn another_message_version_cannot_open_the_service() {
    let d_s = Scratch::new("version");
    let d = &d_s.domain;
    let (node, _) = vcc_ipc::create_node(d, "ut-version").expect("node");
    let _t = Topic::<StereoFeatures>::open(&node, d).expect("service");
    let name = d
        .service_name(vcc_ipc::ServiceKind::StereoFeatures)
        .expect("name");
    let q = vcc_ipc::Qos::of(vcc_ipc::ServiceKind::StereoFeatures);
    let r = node
        .service_builder(&name)
        .publish_subscribe::<FeaturesV2>()
        .enable_safe_overflow(q.safe_overflow)
        .history_size(q.history_size)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .open_or_create();
    assert!(
        matches!(
            r,
            Err(iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::IncompatibleTypes
            ))
        ),
        "{:?}",
        r.err()
    );
}

#[test]
fn domains_do_not_see_each_other() {
    let a_s = Scratch::new("isoa");
    let a = &a_s.domain;
    let b_s = Scratch::new("isob");
    let b = &b_s.domain;
    let (na, _) = vcc_ipc::create_node(a, "ut-iso").expect("node a");
    let (nb, _) = vcc_ipc::create_node(b, "ut-iso").expect("node b");
    let ta = Topic::<JointState>::open(&na, a).expect("a");
    let tb = Topic::<JointState>::open(&nb, b).expect("b");
    let pa = ta.publisher().expect("publisher a");
    let sb = tb.subscriber(None).expect("subscriber b");
    pa.publish(&JointState::default()).expect("publish");
    assert!(sb.receive().expect("receive").is_none());
    assert_eq!(tb.number_of_publishers(), 0);
    let names_a: Vec<String> = vcc_ipc::node::list_nodes(a)
        .expect("list")
        .into_iter()
        .map(|n| n.name)
        .collect();
    assert_eq!(names_a, ["ut-iso"]);
}

#[test]
fn domain_names_are_checked() {
    for bad in ["", "a_b", "a/b", "a b", &"x".repeat(49)] {
        assert!(
            matches!(Domain::new(bad), Err(IpcError::InvalidDomain { .. })),
            "{bad:?}"
        );
    }
    let d = Domain::new("vcc").expect("default");
    assert_eq!(
        d.service_name_string(vcc_ipc::ServiceKind::JointCommand),
        "vcc/robot/joint_command"
    );
    assert_eq!(Domain::file_prefix_of("vcc"), None);
    assert_eq!(
        Domain::file_prefix_of("lab-2").as_deref(),
        Some("vcc_lab-2_")
    );
    assert_eq!(Domain::default_domain().name(), "vcc");
}
