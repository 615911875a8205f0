#!/usr/bin/env python3
"""Plots `lux bench accuracy`'s CSV: error versus wall time, log-log, one line
per estimator and sampler (volume and steady image), and the dt and σ sweeps.

    python3 scripts/plot_bench_accuracy.py [CSV] [PNG]

(defaults: target/bench-accuracy/accuracy.csv, target/bench-accuracy/accuracy.png;
needs matplotlib: pip install matplotlib). `lux bench accuracy` runs it itself."""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

src = sys.argv[1] if len(sys.argv) > 1 else "target/bench-accuracy/accuracy.csv"
dst = sys.argv[2] if len(sys.argv) > 2 else "target/bench-accuracy/accuracy.png"
rows = list(csv.DictReader(open(src)))
spp = [r for r in rows if r["sweep"] == "spp"]
dt = [r for r in rows if r["sweep"] == "dt"]
sigma = [r for r in rows if r["sweep"] == "sigma"]

panels = 3 + (1 if dt else 0) + (1 if sigma else 0)
fig, axes = plt.subplots(1, panels, figsize=(4.6 * panels, 4.2))
colours = {"brute": "tab:red", "nee": "tab:blue", "connect": "tab:green"}
styles = {"independent": "-", "sobol": "--"}

for ax, column, title in [
    (axes[0], "volume_rel_rmse", "transient volume"),
    (axes[1], "volume_rel_rmse_no_emitter", "volume, no emitter pixels"),
    (axes[2], "steady_rel_rmse", "steady image"),
]:
    for key in sorted({(r["estimator"], r["sampler"]) for r in spp}):
        pts = sorted((float(r["wall_s"]), float(r[column]), int(r["spp"])) for r in spp if (r["estimator"], r["sampler"]) == key)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], styles.get(key[1], ":"), marker="o", ms=3,
                color=colours.get(key[0], "k"), label=f"{key[0]}, {key[1]}")
        if key[1] == "independent":
            for t, e, n in pts[:: max(1, len(pts) // 4)]:
                ax.annotate(f"{n}", (t, e), textcoords="offset points", xytext=(3, 3), fontsize=7,
                            color=colours.get(key[0], "k"))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time, s")
    ax.set_ylabel("relative RMSE vs reference")
    ax.set_title(f"{title} (labels: spp)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)

i = 3
for sweep, column, xlabel in [(dt, "dt_ps", "bin width dt, ps"), (sigma, "sigma_ps", "pulse σ, ps")]:
    if not sweep:
        continue
    ax = axes[i]
    i += 1
    for sampler in sorted({r["sampler"] for r in sweep}):
        pts = sorted((float(r[column]), float(r["volume_rel_rmse"]), float(r["histogram_bytes"])) for r in sweep if r["sampler"] == sampler)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], styles.get(sampler, ":"), marker="o", ms=3, color="tab:blue",
                label=f"volume RMSE, {sampler}")
    ax.set_xscale("symlog" if column == "sigma_ps" else "log", **({"linthresh": 10} if column == "sigma_ps" else {}))
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("volume relative RMSE")
    spp_budget = sweep[0]["spp"]
    ax.set_title(f"{sweep[0]['sweep']} sweep at {spp_budget} spp ({sweep[0]['estimator']})")
    ax.grid(True, which="both", alpha=0.3)
    if column == "dt_ps":
        mem = ax.twinx()
        pts = sorted({(float(r["dt_ps"]), float(r["histogram_bytes"]) / 2**20) for r in sweep})
        mem.plot([p[0] for p in pts], [p[1] for p in pts], ":", marker="s", ms=3, color="tab:grey", label="histogram MiB")
        mem.set_yscale("log")
        mem.set_ylabel("full-frame histogram, MiB")
        mem.legend(fontsize=8, loc="lower left")
    ax.legend(fontsize=8, loc="upper right")

fig.tight_layout()
fig.savefig(dst, dpi=110)
print(f"{dst}: written")
