#!/usr/bin/env python3
"""The helper of scripts/bench-vs-mitransient.sh: the benchmark scene for both
renderers, one mitransient render, and the error tables.

    bench_vs_mitransient.py scene DIR                      writes DIR/room.json (lux) and DIR/room.xml (Mitsuba)
    bench_vs_mitransient.py mitransient XML W H SPP OUT    renders with mitransient, writes OUT.npy and OUT.json
    bench_vs_mitransient.py lux-volume OUT_DIR NPY         a lux render's EXR bins as one npy (bins, H, W, 3)
    bench_vs_mitransient.py reference A.npy B.npy W H OUT  averages two reference halves into OUT.npy (+ its noise)
    bench_vs_mitransient.py errors REF.npy RUN.npy W H     a run's errors against the reference, as JSON
    bench_vs_mitransient.py compare RUNS.jsonl             the table of paths/s and equal-time errors
    bench_vs_mitransient.py plot RUNS.jsonl PNG            error versus tracing time and paths/s, one line per renderer

The scene is the gilded room with rectangle walls (Mitsuba stores spheres in
float32, which loses ~0.7 % of the indirect light on radius-1000 m sphere
walls) and a perfect gold mirror (lux's fuzzy metal has no Mitsuba
counterpart; fuzz 0 is Mitsuba's `conductor` with material `none`). Both
renderers bin light by optical path from the pinhole: lux into 40 ps bins
with its 50 ps Gaussian pulse; mitransient into 4 ps box bins (in optical
path length) over a window 8σ wider on each side, to which this script
applies the same Gaussian, integrated over each 40 ps bin, in numpy.
"""
import json
import math
import statistics
import sys
import time

import numpy as np

C = 299_792_458.0
BINS, DT_PS, SIGMA_PS = 200, 40.0, 50.0
FINE_PS = 4.0  # mitransient's box bins, ≪ σ: the box adds (4 ps)²/12 to σ² = 2500 ps²
PAD_PS = 8 * SIGMA_PS

CAMERA = dict(look_from=[0.0, 0.27, 0.85], look_at=[0.0, 0.27, 0.0], up=[0.0, 1.0, 0.0], vfov_deg=40.0)
CREAM = [0.82, 0.76, 0.62]
# Rectangle walls where the sphere walls' surfaces are (floor y = 0, ceiling
# y = 0.55, back z = −0.55, sides x = ±0.275), reaching past the camera.
Z_FRONT = 1.5
WALLS = [  # name, corner, edge_u, edge_v (edge_u × edge_v points into the room), albedo
    ("floor", [-0.275, 0.0, Z_FRONT], [0.55, 0.0, 0.0], [0.0, 0.0, -(Z_FRONT + 0.55)], CREAM),
    ("ceiling", [-0.275, 0.55, -0.55], [0.55, 0.0, 0.0], [0.0, 0.0, Z_FRONT + 0.55], CREAM),
    ("back wall", [-0.275, 0.0, -0.55], [0.55, 0.0, 0.0], [0.0, 0.55, 0.0], CREAM),
    ("left wall", [-0.275, 0.0, Z_FRONT], [0.0, 0.0, -(Z_FRONT + 0.55)], [0.0, 0.55, 0.0], [0.55, 0.25, 0.10]),
    ("right wall", [0.275, 0.0, -0.55], [0.0, 0.0, Z_FRONT + 0.55], [0.0, 0.55, 0.0], [0.50, 0.35, 0.10]),
]
GOLD = dict(center=[-0.10, 0.10, -0.30], radius=0.10, albedo=[1.00, 0.78, 0.35])
SATIN = dict(center=[0.13, 0.08, -0.20], radius=0.08, albedo=[0.78, 0.58, 0.22])
EMITTER = dict(center=[0.0, 0.50, -0.30], radius=0.04, radiance=[50.0, 38.0, 18.0])


def write_scene(out_dir):
    objects = [
        {"name": n, "shape": {"type": "quad", "corner": c, "edge_u": u, "edge_v": v},
         "material": {"type": "lambertian", "albedo": a}}
        for n, c, u, v, a in WALLS
    ]
    objects += [
        {"name": "gold sphere", "shape": {"type": "sphere", "center": GOLD["center"], "radius": GOLD["radius"]},
         "material": {"type": "metal", "albedo": GOLD["albedo"], "fuzz": 0.0}},
        {"name": "satin-gold sphere", "shape": {"type": "sphere", "center": SATIN["center"], "radius": SATIN["radius"]},
         "material": {"type": "lambertian", "albedo": SATIN["albedo"]}},
        {"name": "emitter", "shape": {"type": "sphere", "center": EMITTER["center"], "radius": EMITTER["radius"]},
         "material": {"type": "emitter", "radiance": EMITTER["radiance"]}},
    ]
    json.dump({"camera": CAMERA, "objects": objects}, open(f"{out_dir}/room.json", "w"), indent=1)

    v = lambda x: ", ".join(repr(float(c)) for c in x)  # noqa: E731
    rects = []
    for n, c, u, w, a in WALLS:
        c, u, w = np.array(c), np.array(u), np.array(w)
        # Mitsuba's rectangle is [−1, 1]² in xy facing +z: columns u/2, w/2, n, translation centre.
        n = np.cross(u, w)
        n /= np.linalg.norm(n)
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = u / 2, w / 2, n, c + u / 2 + w / 2
        rows = " ".join(repr(float(x)) for x in m.flatten())
        rects.append(f'''  <shape type="rectangle"><!-- {n} -->
    <transform name="to_world"><matrix value="{rows}"/></transform>
    <bsdf type="twosided"><bsdf type="diffuse"><rgb name="reflectance" value="{v(a)}"/></bsdf></bsdf>
  </shape>''')
    xml = f'''<scene version="3.0.0">
  <integrator type="transient_path"><integer name="max_depth" value="8"/><integer name="rr_depth" value="4"/></integrator>
  <sensor type="perspective">
    <float name="fov" value="{CAMERA["vfov_deg"]}"/><string name="fov_axis" value="y"/>
    <float name="near_clip" value="1e-6"/><float name="far_clip" value="1000"/>
    <transform name="to_world"><lookat origin="{v(CAMERA["look_from"])}" target="{v(CAMERA["look_at"])}" up="{v(CAMERA["up"])}"/></transform>
    <sampler type="independent"><integer name="sample_count" value="1"/></sampler>
    <film type="transient_hdr_film">
      <integer name="width" value="$width"/><integer name="height" value="$height"/>
      <integer name="temporal_bins" value="{fine_bins()}"/>
      <float name="start_opl" value="{repr(fine_start_s() * C)}"/>
      <float name="bin_width_opl" value="{repr(FINE_PS * 1e-12 * C)}"/>
      <rfilter type="box"/>
    </film>
  </sensor>
{chr(10).join(rects)}
  <shape type="sphere"><point name="center" value="{v(GOLD["center"])}"/><float name="radius" value="{GOLD["radius"]}"/>
    <bsdf type="conductor"><string name="material" value="none"/><rgb name="specular_reflectance" value="{v(GOLD["albedo"])}"/></bsdf>
  </shape>
  <shape type="sphere"><point name="center" value="{v(SATIN["center"])}"/><float name="radius" value="{SATIN["radius"]}"/>
    <bsdf type="diffuse"><rgb name="reflectance" value="{v(SATIN["albedo"])}"/></bsdf>
  </shape>
  <shape type="sphere"><point name="center" value="{v(EMITTER["center"])}"/><float name="radius" value="{EMITTER["radius"]}"/>
    <bsdf type="diffuse"><rgb name="reflectance" value="0, 0, 0"/></bsdf>
    <emitter type="area"><rgb name="radiance" value="{v(EMITTER["radiance"])}"/></emitter>
  </shape>
</scene>
'''
    open(f"{out_dir}/room.xml", "w").write(xml)


def fine_start_s():
    # The window's early pad would start before t = 0, where no optical path
    # lies; the fine bins start at 0 (nothing arrives before 3.7 ns anyway).
    return 0.0


def fine_bins():
    return int(round((BINS * DT_PS + PAD_PS) / FINE_PS))


def gaussian_matrix():
    """(fine bins, lux bins): the 50 ps Gaussian centred on each fine bin's centre, integrated over each 40 ps bin."""
    centres = (fine_start_s() * 1e12) + (np.arange(fine_bins()) + 0.5) * FINE_PS
    edges = np.arange(BINS + 1) * DT_PS
    z = (edges[None, :] - centres[:, None]) / SIGMA_PS
    z = np.clip(z, -8, 8)
    cdf = 0.5 * np.vectorize(math.erfc)(-z / math.sqrt(2))
    return np.diff(cdf, axis=1)


def render_mitransient(xml, width, height, spp, out):
    started = time.perf_counter()
    import drjit as dr
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    import mitransient  # noqa: F401  (registers the transient plugins)

    text = open(xml).read().replace("$width", str(width)).replace("$height", str(height))
    scene = mi.load_string(text)
    loaded = time.perf_counter()
    steady, transient = mi.render(scene, spp=spp, seed=spp * 7919 + width)
    transient = np.array(transient)  # forces evaluation
    dr.sync_thread()
    traced = time.perf_counter()
    # (W, H, fine, C) or (H, W, fine, C): the film's layout is (width, height, bins, channels) per its docs.
    t = transient[..., :3].astype(np.float64)
    if t.shape[0] == width and t.shape[1] == height and width != height:
        t = t.transpose(1, 0, 2, 3)
    h, w, f, c = t.shape
    # Only fine bins that hold light (none before the direct light, ~3.3 ns).
    lit = np.flatnonzero(t.any(axis=(0, 1, 3)))
    first = lit[0] if len(lit) else 0
    kernel = gaussian_matrix()[first:]
    flat = t[:, :, first:, :].transpose(0, 1, 3, 2).reshape(-1, f - first)
    volume = (flat @ kernel).reshape(h, w, c, BINS).transpose(3, 0, 1, 2)
    np.save(out + ".npy", volume.astype(np.float32))
    record = {"renderer": "mitransient", "width": width, "height": height, "spp": spp,
              "trace_s": traced - loaded, "startup_s": loaded - started,
              "postprocess_s": time.perf_counter() - traced}
    json.dump(record, open(out + ".json", "w"))
    print(json.dumps(record))


def lux_volume(out_dir, npy):
    import glob

    import OpenEXR

    files = sorted(glob.glob(f"{out_dir}/exr/bin_*.exr"))
    volume = np.stack([OpenEXR.File(p).channels()["RGB"].pixels for p in files])
    np.save(npy, volume.astype(np.float32))


def emitter_pixels(width, height):
    """Pixels whose footprint (8×8 rays) sees the emitter directly or in the mirror, grown by one pixel."""
    eye, at, up = (np.array(CAMERA[k]) for k in ("look_from", "look_at", "up"))
    fwd = (at - eye) / np.linalg.norm(at - eye)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, fwd)
    half_h = math.tan(math.radians(CAMERA["vfov_deg"]) / 2)
    half_w = half_h * width / height
    top_left = eye + fwd - right * half_w + true_up * half_h
    sub = (np.arange(8) + 0.5) / 8
    xs = (np.arange(width)[:, None] + sub[None, :]).reshape(-1) / width
    ys = (np.arange(height)[:, None] + sub[None, :]).reshape(-1) / height
    s, t = np.meshgrid(xs, ys)
    d = top_left + s[..., None] * right * 2 * half_w - t[..., None] * true_up * 2 * half_h - eye
    d /= np.linalg.norm(d, axis=-1, keepdims=True)

    def hit(o, d, sphere):
        f = o - np.array(sphere["center"])
        b = -(f * d).sum(-1)
        disc = sphere["radius"] ** 2 - ((f + b[..., None] * d) ** 2).sum(-1)
        tn = b - np.sqrt(np.maximum(disc, 0))
        return np.where((disc > 0) & (tn > 0), tn, np.inf)

    np.seterr(invalid="ignore")  # rays that miss carry inf·0 through the mirror step; masked below
    o = np.broadcast_to(eye, d.shape)
    t_e, t_g = hit(o, d, EMITTER), hit(o, d, GOLD)
    direct = t_e < t_g
    p = o + d * t_g[..., None]
    n = (p - np.array(GOLD["center"])) / GOLD["radius"]
    r = d - 2 * (d * n).sum(-1, keepdims=True) * n
    mirrored = np.isfinite(t_g) & (t_g < t_e) & np.isfinite(hit(p + n * 1e-9, r, EMITTER))
    sees = (direct | mirrored).reshape(height, 8, width, 8).any(axis=(1, 3))
    grown = sees.copy()
    grown[1:] |= sees[:-1]
    grown[:-1] |= sees[1:]
    grown[:, 1:] |= sees[:, :-1]
    grown[:, :-1] |= sees[:, 1:]
    return grown


def sq_err(x, ref, mask=None):
    """Σ(x − r)² and Σr² over the volume, or over the pixels not in `mask`."""
    if mask is not None:
        x, ref = x[:, ~mask], ref[:, ~mask]
    return float(((x - ref) ** 2).sum()), float((ref**2).sum())


def reference(npy_a, npy_b, width, height, out):
    """Averages two independent reference halves; records their own noise (from their difference)."""
    a, b = np.load(npy_a).astype(np.float64), np.load(npy_b).astype(np.float64)
    ref = 0.5 * (a + b)
    np.save(out + ".npy", ref)
    mask = emitter_pixels(width, height)
    # Var of the mean of two halves is |a − b|²/4.
    noise = {name: sq_err(a, b, m)[0] / 4 for name, m in (("volume", None), ("wall", mask))}
    json.dump({"noise": noise, "masked_pixels": int(mask.sum())}, open(out + ".json", "w"))


def errors(ref_npy, run_npy, width, height):
    """Relative RMSE of a run against the reference, with the reference's own noise subtracted."""
    ref = np.load(ref_npy)
    noise = json.load(open(ref_npy.replace(".npy", ".json")))["noise"]
    x = np.load(run_npy).astype(np.float64)
    out = {}
    for name, m in (("volume", None), ("wall", emitter_pixels(width, height))):
        e, r2 = sq_err(x, ref, m)
        out[name] = math.sqrt(max(e - noise[name], 0.0) / r2)
        out[name + "_raw"] = math.sqrt(e / r2)
        out[name + "_mean_ratio"] = float(x[:, ~m].sum() / ref[:, ~m].sum()) if m is not None else float(x.sum() / ref.sum())
    print(json.dumps(out))


def compare(runs_path):
    runs = [json.loads(line) for line in open(runs_path)]
    print("| size | renderer | spp | rounds | tracing s | process s | M paths/s (tracing) "
          "| rel. RMSE volume | rel. RMSE no-emitter pixels | mean / reference, no-emitter pixels |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    groups = {}
    for r in runs:
        groups.setdefault((r["width"], r["height"], r["renderer"], r["spp"]), []).append(r)
    eff = {}
    med = statistics.median
    for (w, h, renderer, spp), rs in sorted(groups.items()):
        trace, process = med(r["trace_s"] for r in rs), med(r["process_s"] for r in rs)
        vol, wall = med(r["errors"]["volume"] for r in rs), med(r["errors"]["wall"] for r in rs)
        bias = med(r["errors"]["wall_mean_ratio"] for r in rs)
        mps = w * h * spp / trace / 1e6
        print(f"| {w}×{h} | {renderer} | {spp} | {len(rs)} | {trace:.3f} | {process:.2f} | {mps:.3f} "
              f"| {vol:.4f} | {wall:.4f} | {bias:.4f} |")
        # RMSE falls as 1/√time, so error × √time is constant along a
        # renderer's curve, and its ratio is the ratio of errors at equal time.
        eff.setdefault((w, h), {}).setdefault(renderer, {})[spp] = (vol * math.sqrt(trace), wall * math.sqrt(trace), mps)
    print("\nlux / mitransient at equal spp: paths/s ratio, and equal-time error ratios "
          "(error × √tracing time; < 1 means lux has less error in the same time):\n")
    print("| size | lux | spp | paths/s ratio | error ratio, whole volume | error ratio, no-emitter pixels |")
    print("|---|---|---:|---:|---:|---:|")
    for (w, h), by in sorted(eff.items()):
        mit = by.get("mitransient", {})
        for renderer in sorted(r for r in by if r.startswith("lux")):
            lux = by[renderer]
            for spp in sorted(set(lux) & set(mit)):
                print(f"| {w}×{h} | {renderer} | {spp} | {lux[spp][2] / mit[spp][2]:.2f} "
                      f"| {lux[spp][0] / mit[spp][0]:.2f} | {lux[spp][1] / mit[spp][1]:.2f} |")


def plot(runs_path, png):
    """Error against tracing time (log-log; medians over rounds, one point per
    spp) on the whole volume and on the no-emitter pixels, and camera paths/s
    against spp; a row per size. Along a line the error falls as 1/√time, so
    at equal time the lower line has the lower error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    runs = [json.loads(line) for line in open(runs_path)]
    sizes = sorted({(r["width"], r["height"]) for r in runs})
    renderers = sorted({r["renderer"] for r in runs})
    colours = {"lux": "tab:blue", "lux-connect": "tab:green", "mitransient": "tab:orange"}
    labels = {"lux": "lux --estimator nee (default)", "lux-connect": "lux --estimator connect"}
    med = statistics.median
    fig, axes = plt.subplots(len(sizes), 3, figsize=(14, 4.2 * len(sizes)), squeeze=False)
    for row, (w, h) in zip(axes, sizes):
        for renderer in renderers:
            rs = [r for r in runs if (r["width"], r["height"], r["renderer"]) == (w, h, renderer)]
            spps = sorted({r["spp"] for r in rs})
            pts = []
            for spp in spps:
                g = [r for r in rs if r["spp"] == spp]
                trace = med(r["trace_s"] for r in g)
                pts.append((spp, trace, med(r["errors"]["volume"] for r in g), med(r["errors"]["wall"] for r in g)))
            style = dict(marker="o", ms=4, color=colours.get(renderer, "k"), label=labels.get(renderer, renderer))
            row[0].loglog([p[1] for p in pts], [p[2] for p in pts], **style)
            row[1].loglog([p[1] for p in pts], [p[3] for p in pts], **style)
            row[2].semilogx([p[0] for p in pts], [w * h * p[0] / p[1] / 1e6 for p in pts], **style)
            for spp, trace, _, wall in pts:
                row[1].annotate(f"{spp}", (trace, wall), textcoords="offset points", xytext=(4, 3), fontsize=7,
                                color=colours.get(renderer, "k"))
        for ax, title, ylabel in [
            (row[0], "whole volume", "relative RMSE"),
            (row[1], "pixels that do not see the emitter", "relative RMSE"),
            (row[2], "camera paths per second", "M paths/s (tracing time)"),
        ]:
            ax.set_title(f"{w} × {h}: {title}", fontsize=10)
            ax.set_ylabel(ylabel)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
            ax.xaxis.set_minor_formatter(NullFormatter())  # minor labels of a short log axis overlap
            ax.yaxis.set_minor_formatter(NullFormatter())
        row[0].set_xlabel("tracing time, s")
        row[1].set_xlabel("tracing time, s (points labelled with spp)")
        row[2].set_xlabel("samples per pixel")
        row[2].set_ylim(bottom=0)
    fig.suptitle("lux and mitransient on the gilded room with rectangle walls, 2 cores "
                 "(scripts/bench-vs-mitransient.sh)", fontsize=11)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    print(f"wrote {png}")


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "scene":
        write_scene(sys.argv[2])
    elif cmd == "mitransient":
        render_mitransient(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]), sys.argv[6])
    elif cmd == "lux-volume":
        lux_volume(sys.argv[2], sys.argv[3])
    elif cmd == "reference":
        reference(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]), sys.argv[6])
    elif cmd == "errors":
        errors(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]))
    elif cmd == "compare":
        compare(sys.argv[2])
    elif cmd == "plot":
        plot(sys.argv[2], sys.argv[3])
    else:
        sys.exit(__doc__)
