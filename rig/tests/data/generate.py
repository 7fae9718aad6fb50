"""Writes the OpenCV calibration fixtures of rig/tests/import_files.rs with OpenCV's own
cv2.FileStorage (run once by hand: pip install opencv-python-headless; python generate.py).

The rig is configs/parallel.toml's (1280x720, fx = fy = 914 px, cx = 640, cy = 360, 12 cm
baseline) with small changes so that a swapped or transposed value shows: the right camera has
its own intrinsics, both have distortion, R is a 2 deg rotation about y and T has y and z parts.
T is in metres, and in millimetres in stereo_mm.yml.
"""
import cv2
import numpy as np

a = np.deg2rad(2.0)
R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
T = np.array([[-0.12], [0.0005], [0.001]])
M1 = np.array([[914.0, 0, 640], [0, 914, 360], [0, 0, 1]])
M2 = np.array([[916.5, 0, 637.25], [0, 915.75, 362.5], [0, 0, 1]])
D1 = np.array([[-0.05, 0.012, 0.0004, -0.0002, -0.003]])
D2 = np.array([[-0.048, 0.011, -0.0003, 0.0001, 0.0]])
SIZE = (1280, 720)


def size_seq(fs, name):
    """cv::Size as the C++ API writes it: [ 1280, 720 ] / <imageSize>1280 720</imageSize>."""
    fs.startWriteStruct(name, cv2.FileNode_SEQ | cv2.FileNode_FLOW)
    fs.write("", SIZE[0])
    fs.write("", SIZE[1])
    fs.endWriteStruct()


def write(path, items):
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)
    for name, value in items:
        if name == "imageSize":
            size_seq(fs, name)
        else:
            fs.write(name, value)
    fs.release()


# stereoCalibrate output saved by hand, two spellings of the keys
write("stereo.yml", [("image_width", SIZE[0]), ("image_height", SIZE[1]), ("M1", M1),
                     ("D1", D1), ("M2", M2), ("D2", D2), ("R", R), ("T", T)])
write("stereo.xml", [("imageSize", None), ("cameraMatrix1", M1), ("distCoeffs1", D1),
                     ("cameraMatrix2", M2), ("distCoeffs2", D2), ("R", R), ("T", T),
                     ("E", np.eye(3)), ("F", np.eye(3)), ("rms", 0.23)])
write("stereo_mm.yml", [("image_width", SIZE[0]), ("image_height", SIZE[1]), ("M1", M1),
                        ("D1", D1), ("M2", M2), ("D2", D2), ("R", R), ("T", T * 1000.0)])
# the two files of samples/cpp/stereo_calib.cpp (no image size)
R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(M1, D1, M2, D2, SIZE, R, T)
write("intrinsics.yml", [("M1", M1), ("D1", D1), ("M2", M2), ("D2", D2)])
for ext in ("yml", "xml"):
    write("extrinsics." + ext, [("R", R), ("T", T), ("R1", R1), ("R2", R2), ("P1", P1),
                                ("P2", P2), ("Q", Q)])
