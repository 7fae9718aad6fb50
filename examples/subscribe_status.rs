//! Subscribe to the controller's status from Rust: what a monitor or a cell controller does.
//! `ControllerStatus` is published by `vcc-rt` ten times a second (every `loop.status_every`
//! cycles); this prints its state and counters.
//!
//! ```sh
//! cargo run --release --example subscribe_status -- DOMAIN   # default domain: vcc
//! ```

use std::time::Duration;

use vcc_ipc::msgs::{ControllerStatus, FaultReasons};
use vcc_ipc::{Domain, Topic};

/// One line for a status sample: state name, faults or wait reasons, cycles and rejections.
pub fn describe(s: &ControllerStatus) -> String {
    let state = s.controller_state().map_or("unknown", |c| c.name());
    let reasons: Vec<&str> = FaultReasons(s.faults).names().collect();
    format!(
        "state {state}{} | cycles {} | features {} accepted, {} rejected | commands {}",
        if reasons.is_empty() {
            String::new()
        } else {
            format!(" ({})", reasons.join(", "))
        },
        s.cycles,
        s.features_accepted,
        s.features_rejected,
        s.commands_sent
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args()
        .nth(1)
        .unwrap_or_else(|| Domain::DEFAULT.to_owned());
    let domain = Domain::new(&name)?;
    let (node, _) = vcc_ipc::create_node(&domain, "example-subscribe-status")?;
    let sub = Topic::<ControllerStatus>::open(&node, &domain)?.subscriber(None)?;
    println!(
        "listening to {} (Ctrl-C to stop)",
        domain.service_name_string(vcc_ipc::ServiceKind::ControllerStatus)
    );
    loop {
        while let Some(r) = sub.receive()? {
            println!("{}", describe(&r.msg));
        }
        if vcc_ipc::node::wait(&node, Duration::from_millis(50)).is_err() {
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vcc_ipc::msgs::ControllerState;

    #[test]
    fn a_status_sample_is_received_and_described() {
        let domain = Domain::new(&format!("ex-status-{}", std::process::id())).unwrap();
        let (node, _) = vcc_ipc::create_node(&domain, "example-test").unwrap();
        let topic = Topic::<ControllerStatus>::open(&node, &domain).unwrap();
        let sub = topic.subscriber(None).unwrap();
        let publisher = topic.publisher().unwrap();
        let status = ControllerStatus {
            state: ControllerState::Holding as u32,
            faults: FaultReasons::FEATURES_STALE,
            cycles: 1234,
            ..ControllerStatus::default()
        };
        publisher.publish(&status).unwrap();
        let got = sub.receive().unwrap().expect("a sample");
        let line = describe(&got.msg);
        assert!(line.starts_with("state holding"), "{line}");
        assert!(line.contains("cycles 1234"), "{line}");
        assert!(line.contains("features_stale"), "{line}");
    }
}
