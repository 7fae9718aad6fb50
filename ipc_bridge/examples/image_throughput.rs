//! Image throughput of the zero-copy `StereoImages` path against a plain `memcpy` of the same
//! bytes (issue 13's measurement).
//!
//! ```text
//! cargo run --release -p vcc-ipc --example image_throughput [FRAMES] [WIDTH HEIGHT FORMAT]
//! ```
//!
//! One process, publisher and subscriber on one service of a private domain. Per frame:
//! `publish_with` (loan from shared memory, header written, the `stride * height` bytes of both
//! images zero-filled in place, the closure writes one byte per row, send) and
//! `receive_with` (borrow, read one byte per row, release). Bytes copied between publisher and
//! subscriber: 0 (only the sample's offset travels). The reference is `copy_from_slice` of the
//! same two images between two heap buffers (what a copying transport does at least once).
//! Prints frames/s and MB/s of both.

use std::time::Instant;
use vcc_ipc::msgs::{ImageHeader, ImagePublisher, ImageSubscriber, PixelFormat, StereoImages};
use vcc_ipc::{Domain, Topic, create_node};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let frames: usize = args.get(1).map_or(Ok(500), |s| s.parse())?;
    let width: u32 = args.get(2).map_or(Ok(1280), |s| s.parse())?;
    let height: u32 = args.get(3).map_or(Ok(720), |s| s.parse())?;
    let format = match args.get(4).map_or("bgr8", String::as_str) {
        "mono8" => PixelFormat::Mono8,
        _ => PixelFormat::Bgr8,
    };
    let domain = Domain::new(&format!("imgbench-{}", std::process::id()))?;
    let (node, _) = create_node(&domain, "image-throughput")?;
    let topic = Topic::<StereoImages>::open(&node, &domain)?;
    let publisher = ImagePublisher::new(&topic)?;
    let subscriber = ImageSubscriber::new(&topic)?;
    let header = ImageHeader {
        t_capture_ns: 1,
        width,
        height,
        format: Some(format),
        ..ImageHeader::default()
    };
    let bytes = 2 * header.image_bytes();
    let stride = header.stride();
    let mut checksum = 0u64;
    // Warm-up (connections, first touch of the shared memory).
    for _ in 0..20 {
        publisher.publish_with(&header, |_, _| {})?;
        while subscriber.receive_with(|_, _, _| ())?.is_some() {}
    }
    let t0 = Instant::now();
    for i in 0..frames {
        let h = ImageHeader {
            seq: i as u64 + 1,
            ..header
        };
        publisher.publish_with(&h, |_, img| {
            for row in img
                .left
                .chunks_mut(stride)
                .chain(img.right.chunks_mut(stride))
            {
                if let Some(b) = row.first_mut() {
                    *b = i as u8;
                }
            }
        })?;
        while let Some(s) = subscriber.receive_with(|_, img, _| {
            img.left
                .iter()
                .step_by(stride)
                .map(|b| u64::from(*b))
                .sum::<u64>()
        })? {
            checksum = checksum.wrapping_add(s);
        }
    }
    let zc = t0.elapsed().as_secs_f64();

    let src = vec![7u8; bytes];
    let mut dst = vec![0u8; bytes];
    let t1 = Instant::now();
    for i in 0..frames {
        dst.copy_from_slice(&src);
        checksum = checksum.wrapping_add(u64::from(dst[i % bytes]));
        std::hint::black_box(&mut dst);
    }
    let mc = t1.elapsed().as_secs_f64();
    let mb = bytes as f64 * frames as f64 / 1e6;
    println!(
        "image pair {width}x{height} {} = {bytes} bytes, {frames} frames (checksum {checksum})",
        format.name()
    );
    println!(
        "zero-copy publish+receive (incl. in-place zero fill): {:.0} frames/s, {:.0} MB/s, {:.1} us/frame; bytes copied publisher->subscriber: 0",
        frames as f64 / zc,
        mb / zc,
        zc / frames as f64 * 1e6
    );
    println!(
        "memcpy of the same bytes:                             {:.0} frames/s, {:.0} MB/s, {:.1} us/frame",
        frames as f64 / mc,
        mb / mc,
        mc / frames as f64 * 1e6
    );
    drop(subscriber);
    drop(publisher);
    drop(topic);
    drop(node);
    vcc_ipc::node::cleanup_dead_nodes(&domain);
    Ok(())
}
