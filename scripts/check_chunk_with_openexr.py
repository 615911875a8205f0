#!/usr/bin/env python3
"""Reads a Lux Aurumque EXR chunk with the reference OpenEXR library (the
`openexr` package from PyPI) and checks it against the description that
`cargo run -p lux-common --example write_chunk -- FILE` printed.

    python3 scripts/check_chunk_with_openexr.py FILE.exr '<json line>'

Exits non-zero, naming the difference, when the file is not what the
format documentation (common/src/chunk.rs) promises."""
import json
import sys

import numpy as np
import OpenEXR


def main() -> int:
    path, expected = sys.argv[1], json.loads(sys.argv[2])
    failures = []
    with OpenEXR.File(path, separate_channels=True) as f:
        parts = f.parts
        if len(parts) != expected["parts"]:
            failures.append(f"{len(parts)} parts, expected {expected['parts']}")
        total = 0.0
        seen_bins = set()
        for i, part in enumerate(parts):
            h = part.header
            dw = [int(v) for v in np.concatenate(h["dataWindow"])]
            dsp = [int(v) for v in np.concatenate(h["displayWindow"])]
            if dw != expected["data_window"]:
                failures.append(f"part {i}: data window {dw}, expected {expected['data_window']}")
            if dsp != expected["display_window"]:
                failures.append(f"part {i}: display window {dsp}, expected {expected['display_window']}")
            if "PXR24" in str(h["compression"]) or "B44" in str(h["compression"]) or "DWA" in str(h["compression"]):
                failures.append(f"part {i}: lossy compression {h['compression']}")
            fields = dict(entry.split("=", 1) for entry in h["lux.chunk"])
            for key, want in [("job", expected["job"]), ("unit", expected["unit"]),
                              ("sampleStart", expected["sample_start"]), ("sampleCount", expected["sample_count"]),
                              ("bins", expected["bins"])]:
                if fields.get(key) != str(want):
                    failures.append(f"part {i}: lux.chunk {key}={fields.get(key)}, expected {want}")
            first, count = int(fields["firstBin"]), int(fields["binCount"])
            names = set(part.channels.keys())
            want_names = {f"t{k:04d}.{c}" for k in range(first, first + count) for c in "RGB"}
            if names != want_names:
                failures.append(f"part {i}: channels differ: {sorted(names ^ want_names)[:6]}")
            for name, channel in part.channels.items():
                px = channel.pixels
                if px.dtype != np.float32:
                    failures.append(f"part {i}: {name} is {px.dtype}")
                if not np.all(np.isfinite(px)) or np.any(px < 0):
                    failures.append(f"part {i}: {name} has non-finite or negative values")
                total += float(px.astype(np.float64).sum())
            seen_bins.update(range(first, first + count))
        if seen_bins != set(range(expected["bins"])):
            failures.append("parts do not cover every bin")
    if abs(total - expected["sum"]) > 1e-9 * max(1.0, abs(expected["sum"])):
        failures.append(f"sum of all values {total}, expected {expected['sum']}")
    for f in failures:
        print("FAIL:", f)
    print(f"{path}: {'ok' if not failures else 'differs'} ({len(parts)} parts, sum {total:.6g})")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
