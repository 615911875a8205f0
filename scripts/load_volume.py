#!/usr/bin/env python3
"""Loads a finished render's per-bin EXR files into one numpy array and checks
it: `python3 scripts/load_volume.py OUT_DIR [--half]` (`--half`: the render
was made with `--half`). The loading lines are the ones the README shows; the
checks make this script a test of them, and of the EXR files lux writes by
hand, read here by the reference OpenEXR library (CI runs it on a float and
a half render). Needs `pip install numpy openexr`."""
import glob
import json
import sys

import numpy as np
import OpenEXR

args = [a for a in sys.argv[1:] if a != "--half"]
half = "--half" in sys.argv[1:]
out = args[0] if args else "out"

# --- as in the README ---
files = sorted(glob.glob(f"{out}/exr/bin_*.exr"))
volume = np.stack([OpenEXR.File(p).channels()["RGB"].pixels for p in files])  # (bins, H, W, 3), float32
# ---

record = json.load(open(f"{out}/render.json"))
settings = record["spec"]["settings"]
assert volume.shape == (settings["bins"], settings["height"], settings["width"], 3), volume.shape
assert volume.dtype == (np.float16 if half else np.float32), volume.dtype
assert np.all(np.isfinite(volume)) and np.all(volume >= 0)
for p in files[:: max(1, len(files) // 10)] + [f"{out}/steady.exr"]:
    compression = str(OpenEXR.File(p).header()["compression"])
    assert "RLE" in compression, f"{p}: {compression}"
# Tolerances: render.json's curve and steady.exr are from the f64 sums, the
# bins are their f32 (or half) roundings. f32: 2^-24 relative per value, so
# 1e-5 is ample for sums of non-negative values. Half: 2^-11 relative, and
# values under 2^-14 lose more (subnormal spacing 2^-24): rtol 1e-3 and an
# atol of half that spacing per value summed.
pixels = settings["width"] * settings["height"]
rtol, value_atol = (1e-3, 2.0**-25) if half else (1e-5, 0.0)
# The energy curve render.json reports is the per-bin luminance summed over pixels.
lum = (volume.astype(np.float64) * np.array([0.2126, 0.7152, 0.0722])).sum(axis=(1, 2, 3))
assert np.allclose(lum, record["energy_curve"], rtol=rtol, atol=1e-12 + pixels * value_atol), "energy curve differs"
# steady.exr (always float) is the sum over bins.
steady = OpenEXR.File(f"{out}/steady.exr").channels()["RGB"].pixels
assert steady.dtype == np.float32, steady.dtype
sum_atol = 1e-7 + len(files) * value_atol
assert np.allclose(volume.astype(np.float64).sum(axis=0), steady, rtol=rtol, atol=sum_atol), "steady != sum of bins"
print(f"loaded {volume.shape} {volume.dtype} volume from {len(files)} files; first lit bin {int(np.argmax(lum > 0))}; ok")
