#!/usr/bin/env python3
"""Builds docs/preview.png from a finished default render: frames 96, 105, 120
and the steady image side by side at half size. `python3 scripts/make-preview.py [OUT_DIR]`
(needs Pillow)."""
import sys
from PIL import Image

out = sys.argv[1] if len(sys.argv) > 1 else "out"
paths = [f"{out}/frames/frame_{k:04d}.png" for k in (96, 105, 120)] + [f"{out}/steady.png"]
images = [Image.open(p).convert("RGB") for p in paths]
images = [im.resize((im.width // 2, im.height // 2), Image.LANCZOS) for im in images]
strip = Image.new("RGB", (sum(im.width for im in images), max(im.height for im in images)))
x = 0
for im in images:
    strip.paste(im, (x, 0))
    x += im.width
strip.save("docs/preview.png", optimize=True)
print(f"docs/preview.png: {strip.width}×{strip.height}")
