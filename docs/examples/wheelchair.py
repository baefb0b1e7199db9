"""Worked analysis of a real recording: hand-in-forearm orientation in wheelchair propulsion.

One person propels a racing wheelchair for 10 s, recorded by optical motion
capture at 70 Hz (the kineticstoolkit sample, Apache 2.0; see the README beside
the file).  Each push cycle of either hand becomes a trial; ``side`` is the
grouping factor and the cycles of one side are its replicates.  The script
prints every number quoted on the documentation page ``docs/realdata.rst``
and draws its figures.

Run from the checkout (needs ``pip install "orientreg[c3d,plot]"``)::

    python docs/examples/wheelchair.py                  # tables to stdout
    python docs/examples/wheelchair.py --out docs/_static   # + figures and a text copy

The recording ships with the package (:mod:`orientreg.datasets.wheelchair`);
``--data PATH`` runs the same analysis on another C3D file with the same
cluster labels.
"""

import argparse
import io as _stdio
import sys
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pandas as pd

import orientreg.diagnostics as diag
from orientreg import bezier, cycles, io
from orientreg import quaternion as oq
from orientreg.datasets import wheelchair

CLUSTERS = {  # side: (forearm cluster, hand cluster), markers m1, m2, m3
    "L": (["ForearmL1", "ForearmL2", "ForearmL3"], ["GloveL1", "GloveL2", "GloveL3"]),
    "R": (["ForearmR1", "ForearmR2", "ForearmR3"], ["GloveR1", "GloveR2", "GloveR3"]),
}
QUAT = list(cycles.QUAT)
COLORS = {"L": "tab:blue", "R": "tab:red"}


def find_recording(path=None):
    return Path(path) if path is not None else Path(wheelchair.path())


def load(path, max_gap=5, cut="minima"):
    """Markers -> hand-in-forearm orientations per side -> one trial per cycle."""
    names = [m for pair in CLUSTERS.values() for cluster in pair for m in cluster]
    markers = io.read_c3d(path, markers=names)
    rec = pd.concat(
        [cycles.cluster_orientation(markers, *CLUSTERS[s], max_gap=max_gap).assign(side=s)
         for s in CLUSTERS],
        ignore_index=True,
    )
    ts = cycles.segment_cycles(rec, by="side", cut=cut)
    # replicate pairs for the paper's within-subject measure: cycles (1, 2), (3, 4), ...
    pair = (ts.trials["cycle"] + 1) // 2
    ts.trials["pair"] = ts.trials["side"] + pair.map("{:02d}".format)
    return markers, rec, ts


def section(title):
    print()
    print(title)
    print("-" * len(title))


def report(markers, rec, ts, half):
    """Print the analysis; return what the figures need."""
    fmt = lambda x: f"{x:.3f}"  # noqa: E731
    section("Recording")
    print(f"{markers.attrs['n_frames']} frames at {markers.attrs['rate']:.3f} Hz, "
          f"{len(markers.attrs['labels'])} markers, units {markers.attrs['units']!r}")
    for s, g in rec.groupby("side"):
        counts = g["status"].value_counts()
        print(f"side {s}: {counts.get('observed', 0)} frames observed, "
              f"{counts.get('filled', 0)} filled by slerp, {counts.get('missing', 0)} missing")
    for s in CLUSTERS:
        o = cycles.cluster_orientation(markers, *CLUSTERS[s])
        gaps = pd.DataFrame(o.attrs["gaps"])
        print(f"  gaps {s}: " + ", ".join(f"{a}-{b}" if a != b else f"{a}"
                                         for a, b in zip(gaps["start"], gaps["stop"])))

    section("Cycles (cuts at the minima of the angle from the extreme orientation)")
    tab = ts.trials.assign(duration=ts.trials["end"] - ts.trials["start"])
    print(tab.groupby("side").agg(cycles=("cycle", "size"), mean_s=("duration", "mean"),
                                  sd_s=("duration", "std"), filled_frames=("n_filled", "sum"))
          .round(3).to_string())

    sr = ts.slerp_residuals(n_points=50, speed="empirical")
    Z = sr.tangent
    q = ts.quat
    off = ts.offsets
    first = np.repeat(off[:-1], np.diff(off))
    excursion = np.maximum.reduceat(oq.angle(q, q[first]), off[:-1])
    endpoints = oq.angle(q[off[:-1]], q[off[1:] - 1])
    size = diag.curve_distance(Z)
    section("How far the cycles are from a slerp (degrees)")
    geo = pd.DataFrame({"side": ts.trials["side"].to_numpy(),
                        "start-to-end angle": np.degrees(endpoints),
                        "largest excursion from start": np.degrees(excursion),
                        "largest slerp residual": np.degrees(size)})
    print(geo.groupby("side").median().round(1).to_string())

    section("Beta speed profiles (per-cycle fits of alpha(t) ~ BetaCDF(t; a, b))")
    beta = ts.beta_fit().join(ts.trials["side"])
    from scipy.special import betainc

    alpha = ts.speed_profiles()
    trial_of = np.repeat(np.arange(len(ts)), np.diff(off))
    rel = (np.arange(len(q)) - first) / np.repeat(np.diff(off) - 1, np.diff(off))
    fit = betainc(beta["a"].to_numpy()[trial_of], beta["b"].to_numpy()[trial_of], rel)
    beta["max |alpha - fit|"] = np.maximum.reduceat(np.abs(alpha - fit), off[:-1])
    print(beta.groupby("side").median().round(3).to_string())

    section("Error table (radians; subject = replicate pair of cycles, task = side)")
    tab = diag.error_table(ts, subject="pair", task="side", degrees=(2, 3, 4), cv=5)
    print(tab.summary().as_text())
    section("Models of the control points (5-fold cross-validated beside in-sample)")
    models = {"Null": "~ 1", "Side": "~ C(side)", "Side x cycle": "~ C(side) * cycle"}
    cmp = diag.compare_models(sr, models, degrees=(2, 3, 4), cv=5)
    print(cmp.frame.round(3).to_string())
    print("cross-validated:")
    print(cmp.cv_frame.round(3).to_string())

    section("Approximation error of richer bases (cubic B-splines, interior knots)")
    rows = []
    for n_knots in (0, 2, 5, 10):
        P = bezier.fit_curves(Z, 3, t=sr.t, basis="bspline", n_knots=n_knots)
        fit = bezier.eval_curves(P, sr.t, degree=3, basis="bspline", n_knots=n_knots)
        rows.append({"knots": n_knots, "control points": P.shape[1],
                     "approximation": np.median(diag.curve_distance(Z, fit))})
    print(pd.DataFrame(rows).set_index("knots").round(3).to_string())

    section("Tangent-space distortion at the observed residual sizes")
    print(diag.distortion_report(sr).round(3).to_string())

    section("Half cycles (cuts at minima and maxima) for comparison")
    hsr = half.slerp_residuals(n_points=50, speed="empirical")
    hsize = diag.curve_distance(hsr.tangent)
    hh = pd.DataFrame({"side": half.trials["side"].to_numpy(),
                       "phase": half.trials["phase"].to_numpy(), "residual": hsize})
    summary = hh.groupby(["side", "phase"])["residual"].agg(["size", "median"])
    summary["distortion"] = diag.tangent_distortion(np.minimum(summary["median"].to_numpy(), np.pi))
    print(summary.round(3).to_string())
    print("between-cycle spread within (side, phase):",
          fmt(diag.between_subject_error(hsr, task=hh["side"] + hh["phase"])))
    return sr, beta, size, hsize


def figures(out, rec, ts, sr, beta, size, half_size):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.special import betainc

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    # 1. the cut signal and the cuts
    fig, axes = plt.subplots(2, 1, figsize=(8, 3.6), sharex=True, constrained_layout=True)
    for ax, (s, g) in zip(axes, rec.groupby("side")):
        sig, _ = cycles.cut_signal(g[QUAT].to_numpy())
        ax.plot(g["time"], np.degrees(sig), color=COLORS[s], lw=1)
        tr = ts.trials[ts.trials["side"] == s]
        cuts = np.r_[tr["start"].to_numpy(), tr["end"].to_numpy()[-1:]]
        ax.vlines(cuts, 0, np.degrees(sig).max(), color="k", lw=0.5, ls=":")
        filled = g["status"].to_numpy() == "filled"
        ax.plot(g["time"][filled], np.degrees(sig[filled]), "k.", ms=3, label="filled by slerp")
        ax.set_ylabel(f"{s}: angle (deg)")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Hand-in-forearm rotation from the extreme orientation, and the cycle cuts",
                 fontsize=10)
    paths.append(out / "realdata_cycles.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    # 2. slerp-residual curves in three orthogonal, equiscaled views (paper's Figs 5-6)
    Z = sr.tangent
    side = sr.trials["side"].to_numpy()
    fig, axes = plt.subplots(1, 3, figsize=(9, 3.3), constrained_layout=True)
    lim = 1.05 * np.abs(Z).max()
    for ax, (i, j) in zip(axes, [(0, 1), (0, 2), (1, 2)]):
        for s in CLUSTERS:
            for z in Z[side == s]:
                ax.plot(z[:, i], z[:, j], color=COLORS[s], lw=0.7, alpha=0.6)
        ax.plot(0, 0, "k+", ms=8)
        ax.set(xlim=(-lim, lim), ylim=(-lim, lim), aspect="equal",
               xlabel="xyz"[i] + " (rad)", ylabel="xyz"[j] + " (rad)")
    axes[0].plot([], [], color=COLORS["L"], label="left")
    axes[0].plot([], [], color=COLORS["R"], label="right")
    axes[0].legend(fontsize=8, loc="lower left")
    fig.suptitle("Slerp residuals of every push cycle, tangent space at the identity", fontsize=10)
    paths.append(out / "realdata_residuals.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    # 3. speed profiles and their Beta fits
    alpha = ts.speed_profiles()
    off = ts.offsets
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), sharey=True, constrained_layout=True)
    u = np.linspace(0, 1, 101)
    for ax, s in zip(axes, CLUSTERS):
        for k in np.flatnonzero(ts.trials["side"].to_numpy() == s):
            a = alpha[off[k]:off[k + 1]]
            t = np.linspace(0, 1, len(a))
            ax.plot(t, a, color=COLORS[s], lw=0.8, alpha=0.5)
            ax.plot(u, betainc(beta["a"].iloc[k], beta["b"].iloc[k], u), color="k", lw=0.5,
                    alpha=0.5)
        ax.plot([], [], color=COLORS[s], label="observed alpha")
        ax.plot([], [], color="k", lw=0.5, label="Beta CDF fit")
        ax.set(title=f"side {s}", xlabel="relative time")
        ax.legend(fontsize=8, loc="upper left")
    axes[0].set_ylabel("fraction of rotation, alpha")
    paths.append(out / "realdata_speed.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    # 4. tangent distortion against residual size
    r = np.linspace(0, np.pi, 37)
    d = diag.tangent_distortion(r)
    fig, ax = plt.subplots(figsize=(5.5, 3.2), constrained_layout=True)
    ax.plot(np.degrees(r), np.degrees(d), "k-", lw=1, label="largest distortion")
    for s in CLUSTERS:
        ax.plot(np.degrees(size[side == s]), np.full((side == s).sum(), -8.0), "|",
                color=COLORS[s], ms=10, label=f"full cycles, {s}")
    ax.plot(np.degrees(half_size), np.full(len(half_size), -20.0), "|", color="0.4", ms=10,
            label="half cycles, both sides")
    ax.axvline(np.degrees(0.397), color="0.6", ls="--", lw=0.8, label="paper's slerp error")
    ax.set(xlabel="residual size max_t |r(t)| (deg)", ylabel="distortion (deg)", ylim=(-30, 190))
    ax.legend(fontsize=7, loc="center left")
    paths.append(out / "realdata_distortion.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    return paths


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="the C3D file (default: the recording shipped in orientreg.datasets.wheelchair)")
    parser.add_argument("--out", help="directory for the figures and a copy of the text")
    args = parser.parse_args(argv)
    path = find_recording(args.data)
    markers, rec, ts = load(path)
    _, _, half = load(path, cut="both")
    buf = _stdio.StringIO()
    with redirect_stdout(buf):
        sr, beta, size, half_size = report(markers, rec, ts, half)
    text = buf.getvalue()
    print(text)
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "realdata_output.txt").write_text(text.lstrip("\n"))
        for p in figures(args.out, rec, ts, sr, beta, size, half_size):
            print(f"wrote {p} ({p.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
