#!/usr/bin/env python3
"""pydicom peer for pinna's DICOM reader (deform/src/volume_io/dicom.rs).

  dicom_peer.py ct-small EXPECT
      pydicom's CT_small.dcm: copies it to EXPECT/CT_small.dcm and writes what pydicom
      reads from it: EXPECT/hu.f32 (apply_modality_lut, float32, column fastest) and
      EXPECT/meta.json (dims, spacing_m, first_centre_m, axes, series_uid).
  dicom_peer.py series DIR EXPECT [--slices N] [--size W] [--flip] [--no-spacing]
      writes an N-slice W × W series (0.1 mm cubic voxels, uint16 with slope 0.5 and
      intercept -1024) into DIR with file names that do not sort in slice order, then
      reads it back with pydicom (sorted by ImagePositionPatient along the normal) and
      writes EXPECT/hu.f32, EXPECT/meta.json and, for thresholds -300 / 1500 HU,
      EXPECT/labels.u8 in patient axes (x fastest) with its dims and origin in meta.json.
      --flip: row direction -x, slice normal -z. --no-spacing: PixelSpacing left out.
      At most 1009 slices (file names are a permutation modulo 1009).
  dicom_peer.py from-h5 CT.h5 DIR
      writes pinna's HDF5 label volume (/volume [nz, ny, nx] with attributes voxel_size_m, origin_m) as a
      DICOM series (air -1000, tissue 200, landmark 2500 HU; axis-aligned, z slices) and
      DIR/volume.json with thresholds -300 / 1500 HU (needs h5py).

Only numpy and pydicom; nothing here calls pinna.
"""
import json
import os
import shutil
import sys

import numpy as np
import pydicom
from pydicom.data import get_testdata_file
from pydicom.dataset import FileDataset, FileMetaDataset
from pydicom.pixels import apply_modality_lut
from pydicom.uid import ExplicitVRLittleEndian, generate_uid

TISSUE_HU, LANDMARK_HU = -300.0, 1500.0


def read_back(folder_or_file):
    """pydicom's reading of a series: HU stacked in slice order, and its geometry."""
    if os.path.isdir(folder_or_file):
        paths = [os.path.join(folder_or_file, f) for f in os.listdir(folder_or_file) if f.endswith(".dcm")]
    else:
        paths = [folder_or_file]
    ds = [pydicom.dcmread(p) for p in paths]
    iop = np.array(ds[0].ImageOrientationPatient, dtype=float)
    r, c = iop[:3], iop[3:]
    n = np.cross(r, c)
    order = np.argsort([np.dot(np.array(d.ImagePositionPatient, dtype=float), n) for d in ds])
    ds = [ds[i] for i in order]
    hu = np.stack([apply_modality_lut(d.pixel_array, d).astype(np.float64) for d in ds])
    row_mm, col_mm = (float(v) for v in ds[0].PixelSpacing)
    if len(ds) > 1:
        s = [np.dot(np.array(d.ImagePositionPatient, dtype=float), n) for d in ds]
        slice_mm = (s[-1] - s[0]) / (len(s) - 1)
    else:
        slice_mm = float(ds[0].SliceThickness)
    meta = {
        "dims": [int(ds[0].Columns), int(ds[0].Rows), len(ds)],
        "spacing_m": [col_mm * 1e-3, row_mm * 1e-3, slice_mm * 1e-3],
        "first_centre_m": [float(v) * 1e-3 for v in ds[0].ImagePositionPatient],
        "axes": [r.tolist(), c.tolist(), n.tolist()],
        "series_uid": str(ds[0].SeriesInstanceUID),
        "files": [os.path.basename(paths[i]) for i in order],
    }
    return hu, meta


def labels_in_patient_axes(hu, meta):
    """Labels at the thresholds, the array turned so that x, y, z index increases."""
    lab = np.where(hu >= LANDMARK_HU, 2, np.where(hu >= TISSUE_HU, 1, 0)).astype(np.uint8)
    # hu is [k, j, i]; input axis q (0 = i, 1 = j, 2 = k) is numpy axis 2 - q.
    axes = [np.array(a) for a in meta["axes"]]
    target = [int(np.argmax(np.abs(a))) for a in axes]  # patient axis of q
    for q in range(3):
        if axes[q][target[q]] < 0:
            lab = np.flip(lab, axis=2 - q)
    # numpy axis for patient axis p (z, y, x order) is the one of q with target[q] == p.
    perm = [2 - target.index(p) for p in (2, 1, 0)]
    lab = np.ascontiguousarray(np.transpose(lab, perm))
    h = meta["spacing_m"][0]
    dims = [meta["dims"][target.index(p)] for p in range(3)]
    # Corner = smallest voxel centre along each axis minus h/2.
    p0 = np.array(meta["first_centre_m"])
    centres = []
    for ci in (0, meta["dims"][0] - 1):
        for cj in (0, meta["dims"][1] - 1):
            for ck in (0, meta["dims"][2] - 1):
                centres.append(p0 + h * (ci * axes[0] + cj * axes[1] + ck * axes[2]))
    origin = (np.min(centres, axis=0) - h / 2).tolist()
    return lab, dims, origin


def new_ct_slice(name, study_uid, series_uid):
    """An empty CT image dataset with its file meta and UIDs (the tags both writers set)."""
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = pydicom.uid.CTImageStorage
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = FileDataset(name, {}, file_meta=meta, preamble=b"\0" * 128)
    ds.SOPClassUID = meta.MediaStorageSOPClassUID
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.StudyInstanceUID, ds.SeriesInstanceUID = study_uid, series_uid
    ds.Modality = "CT"
    return ds


def write_series(folder, slices, size, flip, no_spacing):
    os.makedirs(folder, exist_ok=True)
    h_mm = 0.1
    r = np.array([-1.0, 0.0, 0.0]) if flip else np.array([1.0, 0.0, 0.0])
    c = np.array([0.0, 1.0, 0.0])
    n = np.cross(r, c)
    series_uid = generate_uid()
    study_uid = generate_uid()
    origin = np.array([-3.0, 2.0, 10.0])  # IPP of slice 0, mm
    jj, ii = np.mgrid[0:size, 0:size]
    rng = np.random.default_rng(7)
    for k in range(slices):
        # A ball of tissue (200 HU) with two landmark dots (2500 HU) in air (-1000 HU).
        x = (ii - size / 2 + 0.5) / size
        y = (jj - size / 2 + 0.5) / size
        z = (k - slices / 2 + 0.5) / max(slices, 1)
        rad = np.sqrt(x * x + y * y + z * z)
        hu = np.where(rad < 0.4, 200.0, -1000.0)
        hu[(np.abs(x - 0.2) < 0.06) & (np.abs(y) < 0.06) & (abs(z) < 0.2)] = 2500.0
        hu[(np.abs(x + 0.1) < 0.06) & (np.abs(y - 0.15) < 0.06) & (abs(z - 0.1) < 0.2)] = 2500.0
        hu += rng.integers(-20, 21, size=hu.shape)  # keeps values off the thresholds' edges
        hu[0, 0] = -1024.0  # the lowest stored value, 0
        stored = np.round((hu + 1024.0) / 0.5).astype(np.uint16)
        # Name order is not slice order: files named by a scrambled number.
        name = os.path.join(folder, f"im{(k * 7919) % 1009:04d}.dcm")
        ds = new_ct_slice(name, study_uid, series_uid)
        ds.InstanceNumber = k + 1
        ds.Rows = size
        ds.Columns = size
        if not no_spacing:
            ds.PixelSpacing = [h_mm, h_mm]
        ds.SliceThickness = h_mm
        ds.ImageOrientationPatient = list(r) + list(c)
        ds.ImagePositionPatient = [round(v, 6) for v in (origin + k * h_mm * n)]
        ds.SamplesPerPixel = 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.BitsAllocated = 16
        ds.BitsStored = 16
        ds.HighBit = 15
        ds.PixelRepresentation = 0
        ds.RescaleSlope = 0.5
        ds.RescaleIntercept = -1024
        ds.PixelData = stored.tobytes()
        ds.save_as(name, enforce_file_format=True)


def main():
    mode = sys.argv[1]
    if mode == "ct-small":
        expect = sys.argv[2]
        os.makedirs(expect, exist_ok=True)
        src = get_testdata_file("CT_small.dcm")
        shutil.copy(src, os.path.join(expect, "CT_small.dcm"))
        hu, meta = read_back(src)
        hu.astype(np.float32).tofile(os.path.join(expect, "hu.f32"))
        json.dump(meta, open(os.path.join(expect, "meta.json"), "w"))
        return
    if mode in ("series", "bench"):
        folder, expect = sys.argv[2], sys.argv[3]
        args = sys.argv[4:]
        get = lambda flag, d: int(args[args.index(flag) + 1]) if flag in args else d
        slices, size = get("--slices", 6), get("--size", 16)
        write_series(folder, slices, size, "--flip" in args, "--no-spacing" in args)
        if mode == "bench" or "--no-spacing" in args:
            return
        os.makedirs(expect, exist_ok=True)
        hu, meta = read_back(folder)
        hu.astype(np.float32).tofile(os.path.join(expect, "hu.f32"))
        lab, dims, origin = labels_in_patient_axes(hu, meta)
        lab.tofile(os.path.join(expect, "labels.u8"))
        meta["label_dims"] = dims
        meta["label_origin_m"] = origin
        json.dump(meta, open(os.path.join(expect, "meta.json"), "w"))
        return
    if mode == "from-h5":
        import h5py

        with h5py.File(sys.argv[2], "r") as f:
            ds_ = f["volume"]
            vol = ds_[...]
            h_mm = round(float(np.ravel(ds_.attrs["voxel_size_m"])[0]) * 1e3, 9)
            origin_mm = np.array(ds_.attrs.get("origin_m", [0.0, 0.0, 0.0]), dtype=float) * 1e3
        folder = sys.argv[3]
        os.makedirs(folder, exist_ok=True)
        hu_of = np.array([-1000.0, 200.0, 2500.0])
        series_uid, study_uid = generate_uid(), generate_uid()
        for k in range(vol.shape[0]):
            name = os.path.join(folder, f"slice{k:04d}.dcm")
            ds = new_ct_slice(name, study_uid, series_uid)
            ds.Rows, ds.Columns = vol.shape[1], vol.shape[2]
            ds.PixelSpacing = [h_mm, h_mm]
            ds.SliceThickness = h_mm
            ds.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
            centre = origin_mm + h_mm / 2 + np.array([0.0, 0.0, k * h_mm])
            ds.ImagePositionPatient = [round(float(v), 6) for v in centre]
            ds.SamplesPerPixel = 1
            ds.PhotometricInterpretation = "MONOCHROME2"
            ds.BitsAllocated, ds.BitsStored, ds.HighBit = 16, 16, 15
            ds.PixelRepresentation = 1
            ds.RescaleSlope, ds.RescaleIntercept = 1, -1024
            ds.PixelData = (hu_of[vol[k]] + 1024).astype(np.int16).tobytes()
            ds.save_as(name, enforce_file_format=True)
        json.dump({"tissue_threshold_hu": TISSUE_HU, "landmark_threshold_hu": LANDMARK_HU},
                  open(os.path.join(folder, "volume.json"), "w"))
        return
    sys.exit(f"unknown mode {mode}")


if __name__ == "__main__":
    main()
