//! Multi-process tests of the process chain's safety interlocks (issue 12, failures 1 and 3):
//!
//! * a service created first by a squatter with other QoS settings (`max_publishers = 4` on
//!   the feature service, 8 on the command service): every process that opens it refuses to
//!   run, naming the service and the setting;
//! * a second live controller (`vcc rt`) cannot take the robot: the robot's command lease
//!   names the first controller's session, the second exits with code 73, the robot applies
//!   none of its commands;
//! * a controller restarted after SIGKILL while a rogue publisher keeps sending: the rogue
//!   (refused and banned while the first controller held the robot) never gets the lease, the
//!   restarted controller does, and sim-robot counts the rogue's refused commands;
//! * a pre-created empty file under the management segment's name (and, as root, a file owned
//!   by another user): start-up fails naming the file instead of hanging.
//!
//! Each test has its own domain, bounds every wait and kills its children on drop. Reaction
//! times are measured and printed (`--nocapture`), not asserted (this machine's scheduling is
//! not under test).

mod ipc_support;
mod rt_support;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use ipc_support::{LONG, TestDomain, VccProcess, wait_for};
use rt_support::{DEMO_CONFIG, RtProcess, camera, robot};
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::iceoryx2::prelude::ipc;
use vcc_ipc::msgs::{CommandMode, JointCommand, JointState, StereoFeatures};
use vcc_ipc::{Message, Qos, Topic};

fn rt(d: &TestDomain) -> RtProcess {
    RtProcess::spawn(&["--config", DEMO_CONFIG, "--domain", &d.name])
}

/// The session id a `vcc rt` logged when it armed (`... session 0x...`).
fn armed_session(rtp: &RtProcess) -> u64 {
    let (_, line) = rtp
        .wait_line(0, LONG, |l| {
            l.contains("armed:") && l.contains("session 0x")
        })
        .unwrap_or_else(|| panic!("never armed: {:#?}", rtp.lines()));
    let hex = line.split("session 0x").nth(1).expect("session");
    u64::from_str_radix(&hex[..16], 16).unwrap_or_else(|e| panic!("{line}: {e}"))
}

/// Creates `M`'s service as a squatter would: the QoS definition except `max_publishers`.
fn squat<M: Message>(
    node: &vcc_ipc::IpcNode,
    d: &TestDomain,
    max_publishers: usize,
) -> vcc_ipc::iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, M, ()> {
    let q = Qos::of(M::SERVICE);
    node.service_builder(&d.domain().service_name(M::SERVICE).unwrap())
        .publish_subscribe::<M>()
        .enable_safe_overflow(q.safe_overflow)
        .history_size(q.history_size)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
        .max_publishers(max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .create()
        .unwrap_or_else(|e| panic!("squatting {}: {e:?}", M::SERVICE))
}

/// Waits for `p` to exit; its exit code, standard error and how long it ran.
fn exit_of(p: &mut VccProcess, started: Instant, what: &str) -> (i32, String, Duration) {
    let st = p
        .wait_exit(LONG)
        .unwrap_or_else(|| panic!("{what} did not exit (hangs): {:#?}", p.errors()));
    let took = started.elapsed();
    (st.code().unwrap_or(-1), p.errors().join("\n"), took)
}

#[test]
fn a_squatted_service_stops_every_process_that_opens_it() {
    let d = TestDomain::new("sec-squat");
    let n = d.name.as_str();
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "t-squatter").expect("node");

    // The feature service with four publisher slots, before the camera starts.
    let features = squat::<StereoFeatures>(&node, &d, 4);
    for (what, args) in [
        (
            "sim-camera",
            vec!["sim-camera", "--domain", n, "--source", "robot", "--quiet"],
        ),
        ("vcc rt", vec!["rt", "--config", DEMO_CONFIG, "--domain", n]),
        ("vcc listen", vec!["listen", "--domain", n]),
    ] {
        let t0 = Instant::now();
        let mut p = VccProcess::spawn(&args);
        let (code, err, took) = exit_of(&mut p, t0, what);
        println!("squatted features: {what} refused after {took:?} (exit {code})");
        assert_eq!(code, 1, "{what}: {err}");
        assert!(
            err.contains("service camera/stereo_features has max_publishers = 4")
                && err.contains("says 1"),
            "{what}: {err}"
        );
    }
    drop(features);

    // The command service with eight slots (the definition has four), before the chain starts.
    let commands = squat::<JointCommand>(&node, &d, 8);
    for (what, args) in [
        ("sim-robot", vec!["sim-robot", "--domain", n, "--quiet"]),
        ("vcc rt", vec!["rt", "--config", DEMO_CONFIG, "--domain", n]),
    ] {
        let t0 = Instant::now();
        let mut p = VccProcess::spawn(&args);
        let (code, err, took) = exit_of(&mut p, t0, what);
        println!("squatted commands: {what} refused after {took:?} (exit {code})");
        assert_eq!(code, 1, "{what}: {err}");
        assert!(
            err.contains("service robot/joint_command has max_publishers = 8")
                && err.contains("says 4"),
            "{what}: {err}"
        );
    }
    drop(commands);
}

/// Collects every sample of `M` (with its arrival time) on a thread of its own.
struct Watch<M: Message> {
    stop: Arc<AtomicBool>,
    handle: Option<std::thread::JoinHandle<Vec<(Instant, M)>>>,
}

impl<M: Message + Send> Watch<M> {
    fn start(d: &TestDomain, name: &str) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let s2 = Arc::clone(&stop);
        let domain = d.domain();
        let name = name.to_owned();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let (node, _) = vcc_ipc::create_node(&domain, &name).expect("node");
            let sub = Topic::<M>::open(&node, &domain)
                .expect("service")
                .subscriber(None)
                .expect("subscriber");
            let _ = ready_tx.send(());
            let mut seen = Vec::new();
            while !s2.load(Ordering::Relaxed) {
                while let Some(r) = sub.receive().expect("receive") {
                    seen.push((Instant::now(), r.msg));
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            seen
        });
        ready_rx.recv_timeout(LONG).expect("the watcher subscribed");
        Self {
            stop,
            handle: Some(handle),
        }
    }

    fn finish(mut self) -> Vec<(Instant, M)> {
        self.stop.store(true, Ordering::Relaxed);
        self.handle
            .take()
            .expect("running")
            .join()
            .expect("watcher")
    }
}

impl<M: Message> Drop for Watch<M> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// `name N` in sim-robot's final lease line (`... other session N, ... banned N, ...`).
fn lease_count(lines: &[String], name: &str) -> u64 {
    let line = lines
        .iter()
        .find(|l| l.starts_with("sim-robot: lease:"))
        .unwrap_or_else(|| panic!("no lease line: {lines:#?}"));
    line.split(&format!("{name} "))
        .nth(1)
        .and_then(|s| s.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no `{name}` in {line}"))
}

#[test]
fn a_second_controller_cannot_take_the_robot() {
    let d = TestDomain::new("sec-second");
    let mut robot = robot(&d);
    let _cam = camera(&d);
    let first = rt(&d);
    first
        .wait_line(0, LONG, |l| l.contains("waiting -> servoing"))
        .unwrap_or_else(|| panic!("never servoing: {:#?}", first.lines()));
    let s1 = armed_session(&first);
    let watch = Watch::<JointState>::start(&d, "t-second-watch");
    let commands = Watch::<JointCommand>::start(&d, "t-second-commands");

    let t0 = Instant::now();
    let mut second = rt(&d);
    let st = second
        .wait_exit(LONG)
        .unwrap_or_else(|| panic!("the second controller runs on: {:#?}", second.lines()));
    let took = t0.elapsed();
    let s2 = armed_session(&second);
    let text = second.lines().join("\n");
    println!("second controller: exit {:?} after {took:?}", st.code());
    assert_eq!(st.code(), Some(73), "{text}");
    assert!(
        text.contains("held by another controller")
            && text.contains(&format!("session {s1:#018x}")),
        "{text}"
    );
    // It said so as soon as it saw the robot's joint states.
    assert!(
        text.contains(&format!(
            "the robot is held by another controller (session {s1:#018x}): not servoing"
        )),
        "{text}"
    );
    assert_ne!(s1, s2);

    // The second one never servoed: all its commands are standstill.
    let commands = commands.finish();
    let of_second: Vec<&JointCommand> = commands
        .iter()
        .map(|(_, c)| c)
        .filter(|c| c.session == s2)
        .collect();
    println!("second controller: {} commands seen", of_second.len());

    assert!(!of_second.is_empty());
    assert!(
        of_second.iter().all(|c| c.values.iter().all(|v| *v == 0.0)),
        "the second controller servoed: {:?}",
        of_second
            .iter()
            .find(|c| c.values.iter().any(|v| *v != 0.0))
    );
    assert!(commands.iter().any(|(_, c)| c.session == s1));

    // The first one kept the robot all along and still servos.
    std::thread::sleep(Duration::from_millis(200));
    let states = watch.finish();
    assert!(!states.is_empty());
    assert!(
        states.iter().all(|(_, s)| s.lease_session == s1),
        "{:?}",
        states
            .iter()
            .map(|(_, s)| s.lease_session)
            .find(|h| *h != s1)
    );
    assert!(
        !first.lines().iter().any(|l| l.contains("held by another")),
        "{:#?}",
        first.lines()
    );
    robot.signal(libc::SIGTERM);
    robot.wait_exit(LONG).expect("sim-robot stops");
    let lines = robot.lines();
    let refused = lease_count(&lines, "other session");
    println!("second controller: sim-robot refused {refused} of its commands");
    assert!(refused >= 1, "{lines:#?}");
    assert_eq!(lease_count(&lines, "granted"), 1, "{lines:#?}");
}

/// First seq of the rogue's commands: far above anything a controller reaches in a test, so an
/// applied rogue command shows in `JointState.last_command_seq`.
const ROGUE_SEQ: u64 = 1 << 40;

/// A rogue producer on its own thread: takes a command publisher as soon as it can (retrying
/// and removing dead nodes, as a process waiting for a free slot would) and then sends a
/// 0.5 rad/s joint-1 velocity command every 2 ms with its own session.
fn start_rogue(
    d: &TestDomain,
    session: u64,
    stop: Arc<AtomicBool>,
    sent: Arc<AtomicU64>,
) -> std::thread::JoinHandle<()> {
    let domain = d.domain();
    std::thread::spawn(move || {
        let (node, _) = vcc_ipc::create_node(&domain, "t-rogue").expect("rogue node");
        let topic = Topic::<JointCommand>::open(&node, &domain).expect("command service");
        let publisher = loop {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            match topic.publisher() {
                Ok(p) => break p,
                Err(_) => {
                    vcc_ipc::node::cleanup_dead_nodes(&domain);
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
        };
        let mut seq = ROGUE_SEQ;
        while !stop.load(Ordering::Relaxed) {
            let _ = publisher.update_connections();
            let mut c = JointCommand {
                t_ns: monotonic_ns(),
                seq,
                session,
                cycle: seq,
                mode: CommandMode::Velocity as u32,
                joints: 6,
                ..JointCommand::default()
            };
            c.values[0] = 0.5;
            if publisher.publish(&c).is_ok() {
                sent.fetch_add(1, Ordering::Relaxed);
            }
            seq += 1;
            std::thread::sleep(Duration::from_millis(2));
        }
    })
}

#[test]
fn a_restarted_controller_takes_the_robot_back_while_a_rogue_waits() {
    let d = TestDomain::new("sec-restart");
    let mut robot = robot(&d);
    let _cam = camera(&d);
    let first = rt(&d);
    first
        .wait_line(0, LONG, |l| l.contains("waiting -> servoing"))
        .unwrap_or_else(|| panic!("never servoing: {:#?}", first.lines()));
    let s1 = armed_session(&first);
    let watch = Watch::<JointState>::start(&d, "t-restart-watch");

    let rogue_session = 0x0bad_0bad_0bad_0bad;
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let rogue = start_rogue(&d, rogue_session, Arc::clone(&stop), Arc::clone(&sent));
    // The rogue sends while the first controller holds the robot.
    wait_for(LONG, || (sent.load(Ordering::Relaxed) >= 50).then_some(())).expect("the rogue sends");

    let killed = Instant::now();
    first.signal(libc::SIGKILL);
    let mut first = first;
    first.wait_exit(LONG).expect("killed");
    // Restart only after the robot's 200 ms lease timeout: the robot is free for a while, and
    // the rogue keeps sending all the time.
    std::thread::sleep(Duration::from_millis(500).saturating_sub(killed.elapsed()));
    let restarted_at = Instant::now();
    let second = rt(&d);
    second
        .wait_line(0, LONG, |l| l.contains("this controller holds the robot"))
        .unwrap_or_else(|| panic!("the restart never got the robot: {:#?}", second.lines()));
    let s2 = armed_session(&second);
    second
        .wait_line(0, LONG, |l| l.contains("waiting -> servoing"))
        .unwrap_or_else(|| panic!("the restart never servoed: {:#?}", second.lines()));
    // The rogue keeps sending for a while with the restarted controller in charge.
    let mark = sent.load(Ordering::Relaxed);
    wait_for(LONG, || {
        (sent.load(Ordering::Relaxed) >= mark + 100).then_some(())
    })
    .expect("the rogue sends on");
    stop.store(true, Ordering::Relaxed);
    rogue.join().expect("rogue");
    let states = watch.finish();

    // Nobody but the two controllers ever held the robot, and no rogue command was applied.
    assert!(
        states
            .iter()
            .all(|(_, s)| [0, s1, s2].contains(&s.lease_session)),
        "a stranger held the lease"
    );
    assert!(
        states.iter().all(|(_, s)| s.last_command_seq < ROGUE_SEQ),
        "a rogue command was applied"
    );
    let freed = states
        .iter()
        .find(|(t, s)| *t >= killed && s.lease_session == 0)
        .map(|(t, _)| *t - killed)
        .expect("the lease was free after the kill");
    let taken = states
        .iter()
        .find(|(_, s)| s.lease_session == s2)
        .map(|(t, _)| *t)
        .expect("the restarted controller's session in the joint states");
    println!(
        "restart: the lease was free {freed:?} after SIGKILL; the controller restarted {:?} \
         after SIGKILL holds it {:?} after its spawn; the rogue sent {} commands",
        restarted_at - killed,
        taken - restarted_at,
        sent.load(Ordering::Relaxed)
    );
    assert_ne!(s1, s2);

    drop(second);
    robot.signal(libc::SIGTERM);
    robot.wait_exit(LONG).expect("sim-robot stops");
    let lines = robot.lines();
    let other = lease_count(&lines, "other session");
    let banned = lease_count(&lines, "banned");
    let granted = lease_count(&lines, "granted");
    println!("restart: sim-robot refused {other} rogue commands while held, {banned} while free");
    assert!(other >= 1, "{lines:#?}");
    assert!(
        banned >= 1,
        "the rogue was not refused while the robot was free: {lines:#?}"
    );
    assert!(
        granted >= 2,
        "both controllers took the lease in turn: {lines:#?}"
    );
    assert!(
        robot
            .errors()
            .iter()
            .any(|l| l.contains(&format!("lease granted to session {s2:#018x}"))),
        "{:#?}",
        robot.errors()
    );
}

/// The management segment's file name of a domain, as iceoryx2 names it (learned from a node
/// created in a scratch domain: `<prefix><hash>_node.<version>.global_mgmt`).
fn management_segment_name(for_domain: &TestDomain) -> String {
    let scratch = TestDomain::new("sec-mgmt-name");
    let domain = scratch.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "t-mgmt-name").expect("node");
    let name = std::fs::read_dir("/dev/shm")
        .expect("/dev/shm")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .find(|n| n.starts_with(&scratch.prefix()) && n.ends_with(".global_mgmt"))
        .expect("a management segment");
    drop(node);
    format!("{}{}", for_domain.prefix(), &name[scratch.prefix().len()..])
}

#[test]
fn a_pre_created_empty_segment_fails_start_up_naming_the_file() {
    let d = TestDomain::new("sec-empty");
    let n = d.name.as_str();
    let path = format!("/dev/shm/{}", management_segment_name(&d));
    std::fs::write(&path, b"").expect("create the empty file");
    for (what, args) in [
        ("vcc listen", vec!["listen", "--domain", n]),
        ("sim-robot", vec!["sim-robot", "--domain", n, "--quiet"]),
        (
            "sim-camera",
            vec!["sim-camera", "--domain", n, "--source", "robot", "--quiet"],
        ),
        ("vcc rt", vec!["rt", "--config", DEMO_CONFIG, "--domain", n]),
    ] {
        let t0 = Instant::now();
        let mut p = VccProcess::spawn(&args);
        let (code, err, took) = exit_of(&mut p, t0, what);
        println!("empty management segment: {what} failed after {took:?} (exit {code})");
        assert_eq!(code, 1, "{what}: {err}");
        assert!(
            err.contains(&path) && err.contains("empty"),
            "{what}: {err}"
        );
    }
    std::fs::remove_file(&path).expect("remove");

    // Another user's file under that name (root only: only root can give a file away).
    // SAFETY: geteuid(2) has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        std::fs::write(&path, [0u8; 16]).expect("create");
        std::os::unix::fs::chown(&path, Some(65534), Some(65534)).expect("chown");
        let t0 = Instant::now();
        let mut p = VccProcess::spawn(&["listen", "--domain", n]);
        let (code, err, took) = exit_of(&mut p, t0, "vcc listen");
        println!("foreign management segment: vcc listen failed after {took:?} (exit {code})");
        assert_eq!(code, 1, "{err}");
        assert!(
            err.contains(&path) && err.contains("belongs to uid 65534"),
            "{err}"
        );
        std::fs::remove_file(&path).expect("remove");
    }
}
