#!/usr/bin/env python3
"""Regenerates stereo_opencv.json with OpenCV (opencv-python-headless) from the
calibration and true points of inputs/stereo_inputs.json:

  pixels_left/right  cv2.projectPoints (left: rvec = tvec = 0; right: rvec = Rodrigues(R), tvec = T)
  points_opencv      cv2.undistortPoints of both pixel sets (normalised coordinates), then
                     cv2.triangulatePoints with [I|0] and [R|T], dehomogenised
  rectify            cv2.stereoRectify(flags=CALIB_ZERO_DISPARITY, alpha=0): R1, R2, P1, P2, Q

OpenCV ignores the skew K[0][1] in all four functions (see deform/src/stereo/calibration.rs).

Usage: python3 stereo_opencv.py [OUT.json]   (default: beside this script)
"""
import json
import sys
from pathlib import Path

import cv2
import numpy as np

import provenance

HERE = Path(__file__).resolve().parent


def main():
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "stereo_opencv.json"
    inp = json.loads((HERE / "inputs" / "stereo_inputs.json").read_text())
    kl, kr = np.array(inp["K_left"], float), np.array(inp["K_right"], float)
    dl, dr = np.array(inp["dist_left"], float), np.array(inp["dist_right"], float)
    r, t = np.array(inp["R"], float), np.array(inp["T"], float)
    x = np.array(inp["points_true"], float)
    size = tuple(int(v) for v in inp["image_size"])

    pl, _ = cv2.projectPoints(x, np.zeros(3), np.zeros(3), kl, dl)
    rvec, _ = cv2.Rodrigues(r)
    pr, _ = cv2.projectPoints(x, rvec, t, kr, dr)
    pl, pr = pl.reshape(-1, 2), pr.reshape(-1, 2)

    nl = cv2.undistortPoints(pl.reshape(-1, 1, 2), kl, dl).reshape(-1, 2)
    nr = cv2.undistortPoints(pr.reshape(-1, 1, 2), kr, dr).reshape(-1, 2)
    p1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    p2 = np.hstack([r, t.reshape(3, 1)])
    xh = cv2.triangulatePoints(p1, p2, nl.T, nr.T)
    xo = (xh[:3] / xh[3]).T

    r1, r2, pp1, pp2, q, _, _ = cv2.stereoRectify(
        kl, dl, kr, dr, size, r, t.reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY, alpha=0
    )

    doc = {
        "source": f"OpenCV {cv2.__version__}: projectPoints, undistortPoints, triangulatePoints, "
        "stereoRectify(CALIB_ZERO_DISPARITY, alpha=0) (validation/reference/stereo_opencv.py)",
        "generated": provenance.generated(
            "stereo_opencv.py", {"numpy": np.__version__, "opencv-python-headless": cv2.__version__}
        ),
    }
    for k in ["distortion_model", "image_size", "K_left", "dist_left", "K_right", "dist_right", "R", "T", "note"]:
        doc[k] = inp[k]
    doc["pixels_left"] = pl.tolist()
    doc["pixels_right"] = pr.tolist()
    doc["points_true"] = inp["points_true"]
    doc["points_opencv"] = xo.tolist()
    doc["rectify"] = {"R1": r1.tolist(), "R2": r2.tolist(), "P1": pp1.tolist(), "P2": pp2.tolist(), "Q": q.tolist()}
    provenance.write(out, doc)


if __name__ == "__main__":
    main()
