#!/usr/bin/env python3
"""Compares two finished renders voxel by voxel: `compare-volumes.py A B`.
Both must be renders of the same job (render.json's spec), every per-bin EXR
must agree to 1e-6 relative: batches merge in another order on a cluster, so
the f64 sums may differ in their last bits and the f32 outputs by one ulp
(6e-8 relative); 1e-6 is the stated margin. Needs `pip install numpy openexr`."""
import glob
import json
import sys

import numpy as np
import OpenEXR


def load(out):
    files = sorted(glob.glob(f"{out}/exr/bin_*.exr"))
    if not files:
        sys.exit(f"{out}: no exr/bin_*.exr files")
    volume = np.stack([OpenEXR.File(p).channels()["RGB"].pixels for p in files]).astype(np.float64)
    steady = OpenEXR.File(f"{out}/steady.exr").channels()["RGB"].pixels.astype(np.float64)
    return json.load(open(f"{out}/render.json")), volume, steady


a_dir, b_dir = sys.argv[1], sys.argv[2]
a_record, a, a_steady = load(a_dir)
b_record, b, b_steady = load(b_dir)
if a_record["spec"] != b_record["spec"]:
    sys.exit("the two renders are of different jobs (render.json spec differs)")
if a.shape != b.shape:
    sys.exit(f"shapes differ: {a.shape} vs {b.shape}")
if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
    sys.exit("non-finite voxels")
if a.sum() <= 0:
    sys.exit("the volume is black: nothing to compare")
rel = np.abs(a - b) / np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-30)
worst = float(rel.max())
steady_rel = float((np.abs(a_steady - b_steady) / np.maximum(np.abs(a_steady), 1e-30)).max())
print(
    f"compared {a.size} voxels ({a.shape[0]} bins of {a.shape[2]}x{a.shape[1]}x3): "
    f"max relative difference {worst:.3g} (volume), {steady_rel:.3g} (steady), tolerance 1e-6"
)
if worst > 1e-6 or steady_rel > 1e-6:
    idx = np.unravel_index(np.argmax(rel), rel.shape)
    sys.exit(f"volumes differ at (bin, y, x, c) = {idx}: {a[idx]} vs {b[idx]}")
print("volumes equal")
