//! [`StereoImages`]: both camera images of one stereo frame in one zero-copy sample, and
//! [`TrueCorners`], the simulation-only true corner pixels of the rendered markers (scoring).
//!
//! **Zero copy.** A `StereoImages` sample is 5.5 MB (capacity for two 1280x720 bgr8 images); it
//! is never built on the stack or copied. The publisher loans an uninitialised sample from the
//! service's shared memory ([`ImagePublisher::publish_with`]: `loan_uninit`), the caller writes
//! the header and the pixels *in place*, and the sample is sent (only an offset travels). A
//! subscriber borrows the sample ([`ImageSubscriber::receive_with`]) and reads the pixels where
//! the publisher wrote them; the Python side wraps the same memory in a numpy array
//! (`vcc_msgs.image_views`). Bytes copied between publisher and subscriber: 0.
//!
//! **Pixels.** Row-major, `height` rows of `stride` bytes each (`stride = width * channels`, no
//! row padding), `channels = 1` for [`PixelFormat::Mono8`] and 3 for [`PixelFormat::Bgr8`]
//! (OpenCV's byte order). Only the first `stride * height` bytes of `left` and `right` are
//! written; the rest of the capacity is unspecified (the pixel arrays are `MaybeUninit<u8>`, so
//! the Rust type makes no claim about them). Pixel `(col, row)` is centred on the image
//! coordinate `(u, v) = (col, row)` px, as in OpenCV: the corners a detector reports compare
//! directly with `vcc_core::camera::Camera::project`.

use super::{MAX_POINTS, Message};
use crate::error::{IpcError, Result};
use crate::ports::{PublisherId, Topic};
use crate::services::ServiceKind;
use core::mem::MaybeUninit;
use iceoryx2::prelude::{BackpressureStrategy, ZeroCopySend, ipc};

/// Largest image width, px.
pub const IMAGE_MAX_WIDTH: u32 = 1280;
/// Largest image height, px.
pub const IMAGE_MAX_HEIGHT: u32 = 720;
/// Bytes of each image array of [`StereoImages`]: 1280 x 720 x 3 (bgr8) = 2 764 800.
pub const IMAGE_CAPACITY: usize = IMAGE_MAX_WIDTH as usize * IMAGE_MAX_HEIGHT as usize * 3;

/// Pixel format of a [`StereoImages`] sample (the `pixel_format` field, a `u32` on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum PixelFormat {
    /// 8-bit grey, 1 byte per pixel.
    Mono8 = 1,
    /// 8-bit blue, green, red, 3 bytes per pixel (OpenCV's order).
    Bgr8 = 2,
}

impl PixelFormat {
    /// Both formats.
    pub const ALL: [PixelFormat; 2] = [Self::Mono8, Self::Bgr8];

    /// Decodes a wire value; `None` for an unknown value.
    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|f| *f as u32 == v)
    }

    /// Bytes per pixel.
    pub const fn channels(self) -> u32 {
        match self {
            Self::Mono8 => 1,
            Self::Bgr8 => 3,
        }
    }

    /// Lower-case name (`mono8`, `bgr8`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Mono8 => "mono8",
            Self::Bgr8 => "bgr8",
        }
    }
}

/// One stereo frame's images (`vcc.StereoImages.v1`, 5 529 656 bytes, align 8). Both images
/// have the same size and format (a stereo pair from one trigger).
#[derive(Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.StereoImages.v1")]
pub struct StereoImages {
    /// Capture time: the middle of the exposure, ns, `CLOCK_MONOTONIC` (the instant the image
    /// shows; features detected in it carry this time as their `t_capture_ns`).
    pub t_capture_ns: u64,
    /// Time the producer published the sample, ns, `CLOCK_MONOTONIC` (`>= t_capture_ns`).
    pub t_publish_ns: u64,
    /// Publication sequence number: +1 per published sample.
    pub seq: u64,
    /// Camera frame counter: +1 per captured frame (a gap means frames the producer dropped).
    pub frame_id: u64,
    /// Exposure duration, ns (the image integrates `t_capture_ns +- exposure_ns / 2`).
    pub exposure_ns: u64,
    /// Image width, px, `1..=IMAGE_MAX_WIDTH`.
    pub width: u32,
    /// Image height, px, `1..=IMAGE_MAX_HEIGHT`.
    pub height: u32,
    /// [`PixelFormat`] wire value.
    pub pixel_format: u32,
    /// Bytes per row, `= width * channels`.
    pub stride: u32,
    /// Left image, the first `stride * height` bytes in use.
    pub left: [MaybeUninit<u8>; IMAGE_CAPACITY],
    /// Right image, the first `stride * height` bytes in use.
    pub right: [MaybeUninit<u8>; IMAGE_CAPACITY],
}

/// Byte offset of the pixel arrays' header (everything before `left`), 56 bytes.
pub const IMAGE_HEADER_BYTES: usize = core::mem::offset_of!(StereoImages, left);

impl core::fmt::Debug for StereoImages {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("StereoImages")
            .field("t_capture_ns", &self.t_capture_ns)
            .field("t_publish_ns", &self.t_publish_ns)
            .field("seq", &self.seq)
            .field("frame_id", &self.frame_id)
            .field("exposure_ns", &self.exposure_ns)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("pixel_format", &self.pixel_format)
            .field("stride", &self.stride)
            .finish_non_exhaustive()
    }
}

impl Default for StereoImages {
    /// An empty header with uninitialised pixels. **5.5 MB**: never build one on the stack
    /// outside a test; publish with [`ImagePublisher::publish_with`], which writes in place.
    fn default() -> Self {
        Self {
            t_capture_ns: 0,
            t_publish_ns: 0,
            seq: 0,
            frame_id: 0,
            exposure_ns: 0,
            width: 0,
            height: 0,
            pixel_format: 0,
            stride: 0,
            left: [MaybeUninit::uninit(); IMAGE_CAPACITY],
            right: [MaybeUninit::uninit(); IMAGE_CAPACITY],
        }
    }
}

impl Message for StereoImages {
    const SERVICE: ServiceKind = ServiceKind::StereoImages;
    const TYPE_NAME: &'static str = "vcc.StereoImages.v1";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_ns(&self) -> u64 {
        self.t_capture_ns
    }
}

/// The header of a [`StereoImages`] sample (everything but the pixels), as the publisher
/// fills it and a subscriber reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ImageHeader {
    /// Capture time (mid-exposure), ns, `CLOCK_MONOTONIC`.
    pub t_capture_ns: u64,
    /// Publication time, ns, `CLOCK_MONOTONIC` (the publisher sets it if left 0).
    pub t_publish_ns: u64,
    /// Publication sequence number.
    pub seq: u64,
    /// Camera frame counter.
    pub frame_id: u64,
    /// Exposure duration, ns.
    pub exposure_ns: u64,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Pixel format.
    pub format: Option<PixelFormat>,
}

impl ImageHeader {
    /// Bytes per row (`width * channels`), 0 without a format.
    pub fn stride(&self) -> usize {
        self.format
            .map_or(0, |f| self.width as usize * f.channels() as usize)
    }

    /// Bytes in use per image (`stride * height`).
    pub fn image_bytes(&self) -> usize {
        self.stride() * self.height as usize
    }

    /// Checks size and format against the capacity: [`IpcError::UnknownValue`] for an unknown
    /// format, [`IpcError::OutOfRange`] for a zero or too large width or height, or a stride
    /// that does not match.
    pub fn check(&self) -> Result<()> {
        if self.format.is_none() {
            return Err(IpcError::UnknownValue {
                field: "pixel_format",
                value: 0,
            });
        }
        for (field, v, max) in [
            ("width", self.width, IMAGE_MAX_WIDTH),
            ("height", self.height, IMAGE_MAX_HEIGHT),
        ] {
            if v == 0 || v > max {
                return Err(IpcError::OutOfRange {
                    field,
                    index: 0,
                    value: f64::from(v),
                    limit: f64::from(max),
                });
            }
        }
        Ok(())
    }

    /// The header of a received sample, checked ([`ImageHeader::check`]; the stride must be
    /// `width * channels`).
    pub fn of(msg: &StereoImages) -> Result<Self> {
        let format = PixelFormat::from_u32(msg.pixel_format).ok_or(IpcError::UnknownValue {
            field: "pixel_format",
            value: msg.pixel_format,
        })?;
        let h = Self {
            t_capture_ns: msg.t_capture_ns,
            t_publish_ns: msg.t_publish_ns,
            seq: msg.seq,
            frame_id: msg.frame_id,
            exposure_ns: msg.exposure_ns,
            width: msg.width,
            height: msg.height,
            format: Some(format),
        };
        h.check()?;
        if msg.stride as usize != h.stride() {
            return Err(IpcError::OutOfRange {
                field: "stride",
                index: 0,
                value: f64::from(msg.stride),
                limit: h.stride() as f64,
            });
        }
        Ok(h)
    }
}

/// The true corner pixels of the markers a simulated camera rendered (`vcc.TrueCorners.v1`,
/// 296 bytes, align 8; simulation only, for scoring a detector). Slots 0..3: corners `c1..c4` of
/// the flange marker (ArUco id 0), slots 4..7: `c1..c4` of the target marker (id 1); a slot is
/// valid when its corner is in front of the camera and inside both images. Same units and
/// conventions as [`super::StereoFeatures`]; `t_capture_ns` and `frame_id` equal those of the
/// [`StereoImages`] sample rendered from the same poses.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.TrueCorners.v1")]
pub struct TrueCorners {
    /// Capture time of the rendered frame, ns, `CLOCK_MONOTONIC`.
    pub t_capture_ns: u64,
    /// Publication time, ns, `CLOCK_MONOTONIC`.
    pub t_publish_ns: u64,
    /// Publication sequence number.
    pub seq: u64,
    /// Frame counter of the rendered frame.
    pub frame_id: u64,
    /// Point slots in use, `<= MAX_POINTS`.
    pub n_points: u32,
    /// Bit `i` set = slot `i` valid.
    pub valid_mask: u32,
    /// Left-image pixels `(u, v)`, px.
    pub left: [[f64; 2]; MAX_POINTS],
    /// Right-image pixels `(u, v)`, px.
    pub right: [[f64; 2]; MAX_POINTS],
}

super::points::point_methods!(TrueCorners);

impl Message for TrueCorners {
    const SERVICE: ServiceKind = ServiceKind::TrueCorners;
    const TYPE_NAME: &'static str = "vcc.TrueCorners.v1";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_ns(&self) -> u64 {
        self.t_capture_ns
    }
}

/// A zero-copy publisher of [`StereoImages`].
pub struct ImagePublisher {
    inner: iceoryx2::port::publisher::Publisher<ipc::Service, StereoImages, ()>,
}

impl core::fmt::Debug for ImagePublisher {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ImagePublisher").finish_non_exhaustive()
    }
}

/// The pixel arrays of a loaned sample, the first `stride * height` bytes of each: the caller
/// writes every byte (they start zeroed).
#[derive(Debug)]
pub struct ImagesMut<'a> {
    /// Left image bytes.
    pub left: &'a mut [u8],
    /// Right image bytes.
    pub right: &'a mut [u8],
}

impl ImagePublisher {
    /// A publisher on `topic` with the service's QoS (never blocks).
    pub fn new(topic: &Topic<StereoImages>) -> Result<Self> {
        let q = ServiceKind::StereoImages.qos();
        let inner = topic
            .factory()
            .publisher_builder()
            .max_loaned_samples(q.publisher_max_loaned_samples)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|cause| IpcError::PublisherCreate {
                service: ServiceKind::StereoImages,
                cause,
            })?;
        Ok(Self { inner })
    }

    /// Loans a sample from shared memory, writes `header` into it, zeroes the `stride * height`
    /// bytes of each image in use and lets `fill` write the pixels **in place**, then sends it.
    /// `t_publish_ns` is set to the send time if `header.t_publish_ns` is 0. Returns the number
    /// of subscribers reached. No byte of the images is copied.
    ///
    /// [`ImageHeader::check`] errors are returned before anything is loaned.
    pub fn publish_with(
        &self,
        header: &ImageHeader,
        fill: impl FnOnce(&ImageHeader, ImagesMut<'_>),
    ) -> Result<usize> {
        header.check()?;
        let n = header.image_bytes();
        let mut sample = self.inner.loan_uninit().map_err(IpcError::Loan)?;
        let p: *mut StereoImages = sample.payload_mut().as_mut_ptr();
        // SAFETY: `p` points to one properly aligned, writable `StereoImages` in the loaned
        // shared-memory sample, which this process owns exclusively until `send`. Only the
        // header fields are written as values; the pixel arrays are `MaybeUninit<u8>` (no
        // validity requirement), of which the first `n <= IMAGE_CAPACITY` bytes (checked above:
        // width <= 1280, height <= 720, channels <= 3) are zeroed and then handed out as
        // initialised `u8`. After the writes every field of `StereoImages` is valid, so
        // `assume_init` is sound.
        #[allow(unsafe_code)]
        let sample = unsafe {
            core::ptr::addr_of_mut!((*p).t_capture_ns).write(header.t_capture_ns);
            core::ptr::addr_of_mut!((*p).t_publish_ns).write(header.t_publish_ns);
            core::ptr::addr_of_mut!((*p).seq).write(header.seq);
            core::ptr::addr_of_mut!((*p).frame_id).write(header.frame_id);
            core::ptr::addr_of_mut!((*p).exposure_ns).write(header.exposure_ns);
            core::ptr::addr_of_mut!((*p).width).write(header.width);
            core::ptr::addr_of_mut!((*p).height).write(header.height);
            core::ptr::addr_of_mut!((*p).pixel_format).write(header.format.map_or(0, |f| f as u32));
            core::ptr::addr_of_mut!((*p).stride).write(header.stride() as u32);
            let l = core::ptr::addr_of_mut!((*p).left).cast::<u8>();
            let r = core::ptr::addr_of_mut!((*p).right).cast::<u8>();
            core::ptr::write_bytes(l, 0, n);
            core::ptr::write_bytes(r, 0, n);
            fill(
                header,
                ImagesMut {
                    left: core::slice::from_raw_parts_mut(l, n),
                    right: core::slice::from_raw_parts_mut(r, n),
                },
            );
            if header.t_publish_ns == 0 {
                core::ptr::addr_of_mut!((*p).t_publish_ns)
                    .write(crate::clock::monotonic_ns().max(header.t_capture_ns));
            }
            sample.assume_init()
        };
        sample.send().map_err(IpcError::Send)
    }

    /// Connects to subscribers that appeared since the last call (allocates).
    pub fn update_connections(&self) -> Result<()> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.inner
            .update_connections()
            .map_err(IpcError::Connection)
    }
}

/// The pixels of a received sample, borrowed from shared memory (the first `stride * height`
/// bytes of each image).
#[derive(Debug, Clone, Copy)]
pub struct ImagesRef<'a> {
    /// Left image bytes.
    pub left: &'a [u8],
    /// Right image bytes.
    pub right: &'a [u8],
}

/// A zero-copy subscriber of [`StereoImages`].
pub struct ImageSubscriber {
    inner: iceoryx2::port::subscriber::Subscriber<ipc::Service, StereoImages, ()>,
}

impl core::fmt::Debug for ImageSubscriber {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ImageSubscriber").finish_non_exhaustive()
    }
}

impl ImageSubscriber {
    /// A subscriber on `topic` (the service's buffer size).
    pub fn new(topic: &Topic<StereoImages>) -> Result<Self> {
        let inner = topic
            .factory()
            .subscriber_builder()
            .create()
            .map_err(|cause| IpcError::SubscriberCreate {
                service: ServiceKind::StereoImages,
                cause,
            })?;
        Ok(Self { inner })
    }

    /// Borrows the oldest buffered sample and calls `read` with its checked header, its pixels
    /// in shared memory (no copy) and its publisher; the sample is released when `read`
    /// returns. `Ok(None)` if no sample is buffered; a sample whose header is invalid is
    /// released and its error returned.
    pub fn receive_with<R>(
        &self,
        read: impl FnOnce(&ImageHeader, ImagesRef<'_>, PublisherId) -> R,
    ) -> Result<Option<R>> {
        let Some(sample) = self.inner.receive().map_err(IpcError::Receive)? else {
            return Ok(None);
        };
        let msg: &StereoImages = sample.payload();
        let h = ImageHeader::of(msg)?;
        let n = h.image_bytes();
        let (Some(l), Some(r)) = (msg.left.get(..n), msg.right.get(..n)) else {
            return Err(IpcError::OutOfRange {
                field: "height",
                index: 0,
                value: f64::from(h.height),
                limit: f64::from(IMAGE_MAX_HEIGHT),
            });
        };
        // SAFETY: `MaybeUninit<u8>` and `u8` have the same layout; the publisher contract
        // (module docs, `ImagePublisher::publish_with`) is that the first `stride * height`
        // bytes of both arrays are written before the sample is sent. A foreign producer that
        // breaks it leaves bytes of an earlier sample or the segment's zero fill: shared memory
        // always holds defined bytes at the machine level.
        #[allow(unsafe_code)]
        let images = unsafe {
            ImagesRef {
                left: core::slice::from_raw_parts(l.as_ptr().cast::<u8>(), n),
                right: core::slice::from_raw_parts(r.as_ptr().cast::<u8>(), n),
            }
        };
        Ok(Some(read(&h, images, PublisherId(sample.origin().value()))))
    }

    /// Connects to publishers that appeared since the last call (allocates).
    pub fn update_connections(&self) -> Result<()> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.inner
            .update_connections()
            .map_err(IpcError::Connection)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_checks_size_and_format() {
        let mut h = ImageHeader {
            width: 640,
            height: 480,
            format: Some(PixelFormat::Mono8),
            ..ImageHeader::default()
        };
        assert!(h.check().is_ok());
        assert_eq!(h.image_bytes(), 640 * 480);
        h.format = Some(PixelFormat::Bgr8);
        h.width = 1280;
        h.height = 720;
        assert!(h.check().is_ok());
        assert_eq!(h.image_bytes(), IMAGE_CAPACITY);
        h.width = 1281;
        assert!(matches!(
            h.check(),
            Err(IpcError::OutOfRange { field: "width", .. })
        ));
        h.width = 0;
        assert!(h.check().is_err());
        h.width = 640;
        h.format = None;
        assert!(matches!(h.check(), Err(IpcError::UnknownValue { .. })));
        assert_eq!(PixelFormat::from_u32(3), None);
        assert_eq!(PixelFormat::from_u32(2), Some(PixelFormat::Bgr8));
    }
}
