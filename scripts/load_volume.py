#!/usr/bin/env python3
"""Loads a finished render's per-bin EXR files into one numpy array and checks
it: `python3 scripts/load_volume.py OUT_DIR`. The loading lines are the ones
the README shows; the checks make this script a test of them (CI runs it).
Needs `pip install numpy openexr`."""
import glob
import json
import sys

import numpy as np
import OpenEXR

out = sys.argv[1] if len(sys.argv) > 1 else "out"

# --- as in the README ---
files = sorted(glob.glob(f"{out}/exr/bin_*.exr"))
volume = np.stack([OpenEXR.File(p).channels()["RGB"].pixels for p in files])  # (bins, H, W, 3), float32
# ---

record = json.load(open(f"{out}/render.json"))
settings = record["spec"]["settings"]
assert volume.shape == (settings["bins"], settings["height"], settings["width"], 3), volume.shape
assert volume.dtype == np.float32
assert np.all(np.isfinite(volume)) and np.all(volume >= 0)
# The energy curve render.json reports is the per-bin luminance summed over pixels.
lum = (volume.astype(np.float64) * np.array([0.2126, 0.7152, 0.0722])).sum(axis=(1, 2, 3))
assert np.allclose(lum, record["energy_curve"], rtol=1e-5, atol=1e-12), "energy curve differs"
# steady.exr is the sum over bins.
steady = OpenEXR.File(f"{out}/steady.exr").channels()["RGB"].pixels.astype(np.float64)
assert np.allclose(volume.astype(np.float64).sum(axis=0), steady, rtol=1e-5, atol=1e-7), "steady != sum of bins"
print(f"loaded {volume.shape} float32 volume from {len(files)} files; first lit bin {int(np.argmax(lum > 0))}; ok")
