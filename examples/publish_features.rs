//! Publish stereo features from Rust: what a perception process (your marker detector) does.
//! It opens the `StereoFeatures` service of a domain with the project's QoS and publishes the
//! four corner pixels of both cameras with their capture time on `CLOCK_MONOTONIC`.
//!
//! ```sh
//! cargo run --release --example publish_features -- DOMAIN   # default domain: vcc
//! ```
//!
//! Here the pixels are the projection of a marker 1 m in front of rig O's left camera, 30 frames
//! at 30 Hz; a real producer fills them from its detector.

use std::time::Duration;

use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::{Mat3, Vec3};
use vcc_ipc::msgs::StereoFeatures;
use vcc_ipc::{Domain, Topic};

/// One feature message of an observation, stamped `t_capture_ns` (CLOCK_MONOTONIC, ns).
pub fn message(obs: &StereoObservation, seq: u64, t_capture_ns: u64) -> StereoFeatures {
    let mut f = StereoFeatures {
        t_capture_ns,
        t_publish_ns: vcc_ipc::clock::monotonic_ns(),
        seq,
        frame_id: seq,
        ..StereoFeatures::default()
    };
    f.set_observation(obs);
    f
}

/// The example's observation: rig O's marker at its workspace centre.
pub fn observation() -> Result<StereoObservation, vcc_core::Error> {
    let setup = vcc_core::rigs::rig_o()?;
    StereoObservation::project(
        &setup.rig,
        &SquareMarker::default(),
        &Vec3::zeros(),
        &(setup.world.r * Mat3::identity()),
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args()
        .nth(1)
        .unwrap_or_else(|| Domain::DEFAULT.to_owned());
    let domain = Domain::new(&name)?;
    let (node, _) = vcc_ipc::create_node(&domain, "example-publish-features")?;
    let publisher = Topic::<StereoFeatures>::open(&node, &domain)?.publisher()?;
    let obs = observation()?;
    for seq in 1..=30 {
        let t = vcc_ipc::clock::monotonic_ns();
        let reached = publisher.publish(&message(&obs, seq, t))?;
        println!("frame {seq}: {reached} subscriber(s)");
        vcc_ipc::node::wait(&node, Duration::from_millis(33))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_published_frame_arrives_unchanged() {
        let domain = Domain::new(&format!("ex-pub-{}", std::process::id())).unwrap();
        let (node, _) = vcc_ipc::create_node(&domain, "example-test").unwrap();
        let topic = Topic::<StereoFeatures>::open(&node, &domain).unwrap();
        let sub = topic.subscriber(None).unwrap();
        let publisher = topic.publisher().unwrap();
        let obs = observation().unwrap();
        let msg = message(&obs, 1, 42);
        assert_eq!(publisher.publish(&msg).unwrap(), 1);
        let got = sub.receive().unwrap().expect("a sample");
        assert_eq!(got.msg, msg);
        assert_eq!(got.msg.to_observation().unwrap(), obs);
    }
}
