#!/usr/bin/env python3
"""ArUco perception process: stereo images in, StereoFeatures (and a Target) out.

    python3 perception.py --domain vcc                        # images from <domain>/camera/stereo_images
    python3 perception.py --cameras 0,2                       # two V4L2 cameras (/dev/video0, /dev/video2)
    python3 perception.py --videos left.mp4,right.mp4         # two video files
    python3 perception.py --track --target-offset 118,20,-100 # also publish a Target from marker id 1

Images: from the ``StereoImages`` service (zero copy: the detector runs on numpy arrays over the
sample's shared memory, ``vcc_msgs.image_views``), or from two ``cv2.VideoCapture`` sources
read one after the other (capture time = the monotonic clock after both reads; a webcam pair
without a hardware trigger is only approximately synchronous).

Detection: OpenCV's ``cv2.aruco.ArucoDetector`` (dictionary ``--dict``, default DICT_4X4_50)
with sub-pixel corner refinement (``CORNER_REFINE_SUBPIX``) on both images. A marker is used
only if it is found in both images and the two detections are consistent (``consistent``: same
winding, matching side-length ratios and area ratio); otherwise the frame publishes nothing for
it: **no feature sample rather than a wrong one**.

**Corner order (the one place it is defined).** OpenCV returns the four corners of a marker
in the order (top-left, top-right, bottom-right, bottom-left) of the marker image as printed
(clockwise as seen). The project's corners ``c1..c4`` (docs/method.md §9;
``vcc_core::marker::SquareMarker``: ``c1 = (+h,-h)``, ``c2 = (-h,-h)`` (axis corner),
``c3 = (-h,+h)``, ``c4 = (+h,+h)`` in the marker frame) are
``c_{i+1} = opencv[CORNER_ORDER[i]]`` with ``CORNER_ORDER = (1, 0, 3, 2)``: c1 = printed
top-right, c2 = top-left, c3 = bottom-left, c4 = bottom-right. So the marker frame has ``x_o``
from the printed top-left to the top-right corner, ``y_o`` from top to bottom and ``z_o`` into
the printed face (away from the cameras that read it). ``vcc sim-camera --render``
(sim/src/render) lays its texture this way; mount a printed marker so.

Outputs: ``StereoFeatures`` for the flange marker (``--flange-id``, default 0; slots 0..3 =
c1..c4), stamped with the image's capture time and frame id; with ``--track``, a ``Target``
(kind FEATURES) from the target marker (``--target-id``, default 1): its corners shifted by
``--target-offset DU,DV,DUR[,DVR]`` px (left corners by (DU, DV), right corners by (DUR, DVR),
DVR = DV if omitted). These are image shifts, not the paper's offset on the composite feature
X_s = (u_l, v_l, u_rv) (118, 20, -100) px: u_rv is the right pixel mapped through the virtual
camera's homography, so the right-image shift that gives du_rv = -100 depends on the rig.
``vcc demo --track`` computes the four shifts from the rig (the difference of the two markers'
centre pixels at the start, where the target sits at X_s(flange) - offset), so the offset is
exact at the start and, the shifts being constant, approximate as the target moves (the demo
reports by how much).

Newest frame first: when several image samples are waiting (the detector was slower than the
camera), the older ones are released unprocessed (counted as ``skipped``) so the features never
lag behind by a queue.

``--score FILE`` (simulation): reads the true corners on ``sim/true_corners`` and writes the
detection error statistics and the latency split (image publish->perception receive,
detection of both images, features publish, and capture (mid-exposure)->features published)
as JSON at exit. ``--probe`` prints, for the first image sample, the
addresses of the numpy views and of the shared-memory payload and a checksum, and exits (the
zero-copy test of tests/ipc_images.rs).

Needs the venv of setup_venv.sh (iceoryx2, numpy, opencv-python-headless, pinned). Exits 0 on
SIGINT/SIGTERM or after --count frames, 3 after --timeout s without an image.
"""

import argparse
import ctypes
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vcc_msgs  # noqa: E402

# c_{i+1} = opencv_corners[CORNER_ORDER[i]] (module docs).
CORNER_ORDER = (1, 0, 3, 2)


def make_detector(cv2, dict_name: str):
    """An ArucoDetector for ``dict_name`` with sub-pixel corner refinement."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dict_name))
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 4
    params.cornerRefinementMaxIterations = 50
    params.cornerRefinementMinAccuracy = 0.01
    return cv2.aruco.ArucoDetector(dictionary, params)


def detect(cv2, detector, image):
    """{marker id: [(u, v)] * 4 in the project's order c1..c4} of one image (grey or bgr)."""
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    corners, ids, _ = detector.detectMarkers(image)
    out = {}
    if ids is None:
        return out
    for c, i in zip(corners, ids.ravel()):
        pts = c.reshape(4, 2)
        out[int(i)] = [(float(pts[k][0]), float(pts[k][1])) for k in CORNER_ORDER]
    return out


def _area(q):
    return 0.5 * sum(q[i][0] * q[(i + 1) % 4][1] - q[(i + 1) % 4][0] * q[i][1] for i in range(4))


# Largest accepted area ratio right/left (or left/right) of one marker's two detections. Rig A's
# cameras see the marker with sides of about 40 px (left) and 59 px (right) at its start: an
# area ratio of 2.2, which the former bound of 2.0 rejected in 75 % of its frames.
MAX_AREA_RATIO = 4.0


def consistent(left, right, max_ratio: float = MAX_AREA_RATIO,
               max_side_spread: float = 0.35) -> bool:
    """Whether the left and right detections of one marker can be the same physical square:
    same winding (a mirror or a corner permutation flips or breaks it), area ratio within
    [1/max_ratio, max_ratio], and the four side-length ratios right/left within
    ``max_side_spread`` (relative) of their mean (a different corner assignment in one image
    breaks this)."""
    al, ar = _area(left), _area(right)
    if al == 0 or ar == 0 or (al > 0) != (ar > 0):
        return False
    if not (1.0 / max_ratio <= abs(ar / al) <= max_ratio):
        return False
    ratios = []
    for i in range(4):
        j = (i + 1) % 4
        dl = math.dist(left[i], left[j])
        dr = math.dist(right[i], right[j])
        if dl < 1e-6:
            return False
        ratios.append(dr / dl)
    mean = sum(ratios) / 4
    return all(abs(r - mean) <= max_side_spread * mean for r in ratios)


def features_sample(seq, t_capture_ns, frame_id, left, right):
    s = vcc_msgs.StereoFeatures()
    s.t_capture_ns = t_capture_ns
    s.seq = seq
    s.frame_id = frame_id
    s.n_points = 4
    s.valid_mask = 0xF
    for i in range(4):
        s.left[i][0], s.left[i][1] = left[i]
        s.right[i][0], s.right[i][1] = right[i]
    s.t_publish_ns = max(vcc_msgs.monotonic_ns(), t_capture_ns)
    return s


def target_sample(seq, left, right, offset):
    du, dv, dur, dvr = offset
    t = vcc_msgs.Target()
    t.t_ns = vcc_msgs.monotonic_ns()
    t.seq = seq
    t.kind = vcc_msgs.TARGET_FEATURES
    t.n_points = 4
    t.valid_mask = 0xF
    for i in range(4):
        t.left[i][0], t.left[i][1] = left[i][0] + du, left[i][1] + dv
        t.right[i][0], t.right[i][1] = right[i][0] + dur, right[i][1] + dvr
    for i in range(3):
        t.rotation[i][i] = 1.0
    return t


def percentile(values, q):
    """Nearest-rank percentile (q in 0..100) of a non-empty list."""
    v = sorted(values)
    k = max(0, min(len(v) - 1, math.ceil(q / 100 * len(v)) - 1))
    return v[k]


class Stats:
    """Detection and latency statistics (--score)."""

    def __init__(self):
        self.frames = 0
        self.detected = 0
        self.rejected_inconsistent = 0
        self.skipped = 0  # image samples released unprocessed (a newer one was waiting)
        self.capture_to_image_ns = []  # image capture (mid-exposure) -> image published
        self.errors = []  # per-corner Euclidean error, px
        self.to_perception_ns = []
        self.detection_ns = []
        self.publish_ns = []
        self.capture_to_features_ns = []
        self.truth = {}  # frame_id -> (left[8], right[8], mask)

    def add_truth(self, tc):
        self.truth[tc.frame_id] = (
            [tuple(tc.left[i]) for i in range(8)],
            [tuple(tc.right[i]) for i in range(8)],
            tc.valid_mask,
        )
        if len(self.truth) > 256:
            for k in sorted(self.truth)[:-256]:
                del self.truth[k]

    def score(self, frame_id, slot0, left, right):
        t = self.truth.get(frame_id)
        if t is None:
            return
        tl, tr, mask = t
        for i in range(4):
            if mask >> (slot0 + i) & 1:
                self.errors.append(math.dist(left[i], tl[slot0 + i]))
                self.errors.append(math.dist(right[i], tr[slot0 + i]))

    def summary(self):
        def dist(v):
            if not v:
                return None
            return {"n": len(v), "p50": percentile(v, 50), "p99": percentile(v, 99), "max": max(v)}

        e = self.errors
        return {
            "frames": self.frames,
            "detected": self.detected,
            "detected_fraction": self.detected / self.frames if self.frames else None,
            "rejected_inconsistent": self.rejected_inconsistent,
            "skipped_frames": self.skipped,
            "capture_to_image_published_us": dist([x / 1e3 for x in self.capture_to_image_ns]),
            "corner_error_rms_px": math.sqrt(sum(x * x for x in e) / len(e)) if e else None,
            "corner_error_p99_px": percentile(e, 99) if e else None,
            "corner_error_max_px": max(e) if e else None,
            "corners_scored": len(e),
            "publish_to_perception_us": dist([x / 1e3 for x in self.to_perception_ns]),
            "detection_us": dist([x / 1e3 for x in self.detection_ns]),
            "perception_publish_us": dist([x / 1e3 for x in self.publish_ns]),
            "capture_to_features_published_us": dist(
                [x / 1e3 for x in self.capture_to_features_ns]),
        }


def parse_offset(text):
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) not in (3, 4) or not all(math.isfinite(p) for p in parts):
        raise argparse.ArgumentTypeError("expected DU,DV,DUR or DU,DV,DUR,DVR (px)")
    if len(parts) == 3:
        parts.append(parts[1])
    return tuple(parts)


def open_captures(cv2, spec, is_camera):
    caps = []
    for s in spec.split(","):
        src = int(s) if is_camera else s
        cap = cv2.VideoCapture(src)
        if not cap.isOpened():
            raise SystemExit(f"perception: cannot open {'camera' if is_camera else 'video'} {s}")
        caps.append(cap)
    if len(caps) != 2:
        raise SystemExit("perception: give exactly two sources (left,right)")
    return caps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain", default=vcc_msgs.DEFAULT_DOMAIN)
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--cameras", help="two V4L2 camera indices LEFT,RIGHT (cv2.VideoCapture)")
    src.add_argument("--videos", help="two video files LEFT,RIGHT (cv2.VideoCapture)")
    ap.add_argument("--dict", default="DICT_4X4_50", help="OpenCV ArUco dictionary name")
    ap.add_argument("--flange-id", type=int, default=0)
    ap.add_argument("--target-id", type=int, default=1)
    ap.add_argument("--track", action="store_true", help="publish a Target from the target marker")
    ap.add_argument("--target-offset", type=parse_offset, default=(118.0, 20.0, -100.0, 20.0),
                    metavar="DU,DV,DUR[,DVR]")
    ap.add_argument("--max-area-ratio", type=float, default=MAX_AREA_RATIO,
                    help="largest area ratio between the two images' detections of a marker")
    ap.add_argument("--count", type=int, default=0, help="frames to process (0 = until stopped)")
    ap.add_argument("--timeout", type=float, default=0.0,
                    help="exit 3 after this many seconds without an image (0 = never)")
    ap.add_argument("--score", metavar="FILE", help="score against sim/true_corners, JSON at exit")
    ap.add_argument("--probe", action="store_true", help="zero-copy probe of one image (tests)")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--node-name", default="vcc-perception")
    args = ap.parse_args()

    import cv2

    iox2 = vcc_msgs.load_iceoryx2()
    stop = vcc_msgs.stop_on_signals()
    node = vcc_msgs.create_node(iox2, args.domain, args.node_name)
    detector = make_detector(cv2, args.dict)
    images_sub = None
    captures = None
    if args.cameras or args.videos:
        captures = open_captures(cv2, args.cameras or args.videos, bool(args.cameras))
    else:
        images_service = vcc_msgs.open_service(iox2, node, args.domain, "stereo_images")
        images_sub = vcc_msgs.create_subscriber(images_service)
    if args.probe:
        return probe(images_sub, stop, args.timeout or 10.0)
    feat_service = vcc_msgs.open_service(iox2, node, args.domain, "stereo_features")
    feat_pub = vcc_msgs.create_publisher(iox2, feat_service, "stereo_features")
    target_pub = None
    if args.track:
        target_service = vcc_msgs.open_service(iox2, node, args.domain, "target")
        target_pub = vcc_msgs.create_publisher(iox2, target_service, "target")
    truth_sub = None
    stats = Stats()
    if args.score:
        truth_service = vcc_msgs.open_service(iox2, node, args.domain, "true_corners")
        truth_sub = vcc_msgs.create_subscriber(truth_service)
    print(json.dumps({"ready": True}), flush=True)

    seq = 0
    target_seq = 0
    frame_counter = 0
    last = time.monotonic()
    next_status = last + 1.0
    code = 0
    while not stop["now"] and (args.count == 0 or stats.frames < args.count):
        if truth_sub is not None:
            while True:
                t = truth_sub.receive()
                if t is None:
                    break
                stats.add_truth(t.payload().contents)
                t.delete()
        if images_sub is not None:
            sample = images_sub.receive()
            if sample is None:
                if args.timeout > 0 and time.monotonic() - last > args.timeout:
                    print(f"perception: no image for {args.timeout} s", file=sys.stderr)
                    code = 3
                    break
                time.sleep(0.0005)
                continue
            # Newest first: release the older samples (one borrowed at a time).
            while images_sub.has_samples():
                sample.delete()
                stats.skipped += 1
                nxt = images_sub.receive()
                if nxt is None:
                    sample = None
                    break
                sample = nxt
            if sample is None:
                continue
            t_recv = vcc_msgs.monotonic_ns()
            try:
                header, left_img, right_img = vcc_msgs.image_views(sample.payload())
            except ValueError as e:
                print(f"perception: image rejected: {e}", file=sys.stderr)
                sample.delete()
                continue
            t0 = vcc_msgs.monotonic_ns()
            dl = detect(cv2, detector, left_img)
            dr = detect(cv2, detector, right_img)
            t1 = vcc_msgs.monotonic_ns()
            sample.delete()
            t_capture_ns, frame_id = header["t_capture_ns"], header["frame_id"]
            stats.to_perception_ns.append(t_recv - header["t_publish_ns"])
            stats.capture_to_image_ns.append(header["t_publish_ns"] - t_capture_ns)
        else:
            ok_l, left_img = captures[0].read()
            ok_r, right_img = captures[1].read()
            if not (ok_l and ok_r):
                print("perception: end of the video sources", file=sys.stderr)
                break
            t_capture_ns = vcc_msgs.monotonic_ns()
            frame_counter += 1
            frame_id = frame_counter
            t0 = vcc_msgs.monotonic_ns()
            dl = detect(cv2, detector, left_img)
            dr = detect(cv2, detector, right_img)
            t1 = vcc_msgs.monotonic_ns()
        last = time.monotonic()
        stats.frames += 1
        stats.detection_ns.append(t1 - t0)
        fid = args.flange_id
        if fid in dl and fid in dr:
            if consistent(dl[fid], dr[fid], args.max_area_ratio):
                seq += 1
                s = features_sample(seq, t_capture_ns, frame_id, dl[fid], dr[fid])
                feat_pub.loan_uninit().write_payload(s).send()
                t_sent = vcc_msgs.monotonic_ns()
                stats.publish_ns.append(t_sent - t1)
                stats.capture_to_features_ns.append(t_sent - t_capture_ns)
                stats.detected += 1
                stats.score(frame_id, 0, dl[fid], dr[fid])
            else:
                stats.rejected_inconsistent += 1
        tid = args.target_id
        if tid in dl and tid in dr and consistent(dl[tid], dr[tid], args.max_area_ratio):
            stats.score(frame_id, 4, dl[tid], dr[tid])
            if target_pub is not None:
                target_seq += 1
                t = target_sample(target_seq, dl[tid], dr[tid], args.target_offset)
                target_pub.loan_uninit().write_payload(t).send()
        if not args.quiet and time.monotonic() >= next_status:
            next_status += 1.0
            print(f"perception: frames={stats.frames} published={seq} targets={target_seq} "
                  f"inconsistent={stats.rejected_inconsistent} skipped={stats.skipped}",
                  flush=True)
    if args.score:
        with open(args.score, "w") as f:
            json.dump(stats.summary(), f, indent=1)
    print(f"perception: stopped; {stats.frames} frames, {seq} published", flush=True)
    return code


def probe(images_sub, stop, timeout):
    """Prints the zero-copy evidence for one image sample as JSON and exits 0 (3 on timeout)."""
    t0 = time.monotonic()
    while not stop["now"]:
        sample = images_sub.receive()
        if sample is None:
            if time.monotonic() - t0 > timeout:
                return 3
            time.sleep(0.001)
            continue
        ptr = sample.payload()
        header, left, right = vcc_msgs.image_views(ptr)
        payload_addr = ctypes.addressof(ptr.contents)
        out = {
            "payload_ptr": int(sample.payload_ptr),
            "payload_addr": payload_addr,
            "left_data": left.__array_interface__["data"][0],
            "right_data": right.__array_interface__["data"][0],
            "left_offset": vcc_msgs.StereoImages.left.offset,
            "right_offset": vcc_msgs.StereoImages.right.offset,
            "owndata": bool(left.flags.owndata or right.flags.owndata),
            "writeable": bool(left.flags.writeable),
            "shape": list(left.shape),
            "left_sum": int(left.sum(dtype="uint64")),
            "right_sum": int(right.sum(dtype="uint64")),
            "left_first": [int(x) for x in left.reshape(-1)[:8]],
            "seq": header["seq"],
            "frame_id": header["frame_id"],
        }
        sample.delete()
        print(json.dumps(out), flush=True)
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
