"""Write ``spm1d_data.csv`` and ``spm1d_oracle.json``: spm1d's two-sample Hotelling T2.

Two groups of tangent curves (6 and 5 trials, 21 points, 3 components, pinned
ends as slerp residuals, a bump in group ``b`` on t in [0.5, 0.8]); spm1d
0.4.55 on the interior points (``SlerpResiduals.to_spm1d(by="g",
drop_ends=True)``): ``spm1d.stats.hotellings2`` (the T2 field ``z`` and the
random-field critical value ``zstar_rft`` at 5%) and
``spm1d.stats.nonparam.hotellings2(...).inference(0.05, iterations=-1)``
(every one of the 462 relabellings: the permutation critical value
``zstar_perm``, its clusters and the sorted maxima of its 462-permutation
distribution, ``max_perm``).  ``tests/test_oracles.py`` compares
``curve_test``'s statistic with ``z`` and its permutation maxima with a plain
enumeration of the 462 relabellings.  spm1d's own permutation maxima are
frozen for the record but not compared: they are not the maxima of the
relabelled T2 fields (they differ from a direct enumeration by up to 11 at
the top, e.g. 107.6 where the observed labelling gives 109.3); why was not
investigated.  ``zstar_rft`` is spm1d's random-field threshold, which
orientreg does not compute.  spm1d is GPL and needs numpy < 2: run this in a throwaway
environment, never imported by orientreg or its tests::

    python3 -m venv /tmp/spm1d_venv
    /tmp/spm1d_venv/bin/pip install "numpy<2" "scipy<1.14" "matplotlib<3.9" spm1d==0.4.55
    cd tests/results && /tmp/spm1d_venv/bin/python spm1d_oracle.py
"""

import json

import numpy as np
import spm1d

N_A, N_B, M = 6, 5, 21


def main():
    rng = np.random.default_rng(20261221)
    t = np.linspace(0.0, 1.0, M)
    shape = np.sin(np.pi * t)[None, :, None]
    Z = rng.normal(0.0, 0.05, (N_A + N_B, M, 3)) * shape
    bump = np.exp(-0.5 * ((t - 0.65) / 0.07) ** 2)
    Z[N_A:, :, 0] += 0.08 * bump
    Z[:, [0, -1]] = 0.0
    g = np.array(["a"] * N_A + ["b"] * N_B)
    rows = [(i, g[i], k, *Z[i, k]) for i in range(len(g)) for k in range(M)]
    with open("spm1d_data.csv", "w") as f:
        f.write("trial,g,point,x,y,z\n")
        f.writelines(f"{i},{gi},{k},{x!r},{y!r},{z!r}\n" for i, gi, k, x, y, z in rows)
    A, B = Z[g == "a", 1:-1], Z[g == "b", 1:-1]
    par = spm1d.stats.hotellings2(A, B)
    pi = par.inference(0.05)
    nonp = spm1d.stats.nonparam.hotellings2(A, B)
    ni = nonp.inference(0.05, iterations=-1)
    out = {
        "spm1d": spm1d.__version__, "numpy": np.__version__, "t": t.tolist(),
        "z": np.asarray(par.z).tolist(), "zstar_rft": float(pi.zstar),
        "z_perm": np.asarray(nonp.z).tolist(), "zstar_perm": float(ni.zstar),
        "n_perm_unique": int(nonp.nPermUnique),
        "max_perm": np.sort(np.asarray(nonp.permuter.Z)).tolist(),
        "clusters_perm": [[float(e) for e in c.endpoints] for c in ni.clusters],
    }
    with open("spm1d_oracle.json", "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
