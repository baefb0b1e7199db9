"""Export the synthetic grasp study as gzipped CSV files.

Run from the checkout root::

    python -m orientreg.datasets.grasp.export datasets_synthetic/grasp

It writes ``trajectories.csv.gz``, ``trials.csv.gz``, ``subjects.csv.gz``,
``markers.csv.gz`` and ``truth_trials.csv.gz``; the gzip headers carry no
time stamp, so the same study gives the same bytes.
"""

import argparse
import os
import sys

from orientreg.datasets.grasp.generator import DEFAULT_SEED, generate

__all__ = ["export", "FILES", "FLOAT_FORMAT"]

FLOAT_FORMAT = "%.10g"
FILES = ("trajectories", "trials", "subjects", "markers", "truth_trials")
# markers are stored to the micrometre and the rotation matrices to 1e-8
MARKER_DECIMALS = {"position": 6, "rotation": 8}


def tables(study, names=FILES):
    """The exported tables of a generated study, by file stem, as written.

    Marker positions are rounded to ``MARKER_DECIMALS["position"]`` decimals
    (metres) and the hand rotation matrices to ``MARKER_DECIMALS["rotation"]``;
    every other float is written with ``FLOAT_FORMAT``.

    Parameters
    ----------
    study : dict
        As returned by :func:`orientreg.datasets.grasp.generate`.
    names : sequence of str, default FILES

    Returns
    -------
    dict of str to pandas.DataFrame

    Examples
    --------
    >>> from orientreg.datasets.grasp import generate
    >>> tabs = tables(generate(), names=("trials", "truth_trials"))
    >>> {k: v.shape for k, v in tabs.items()}
    {'trials': (1088, 13), 'truth_trials': (1088, 14)}
    """
    out = {}
    for name in names:
        if name == "truth_trials":
            out[name] = study["truth"]["trials"]
        elif name == "markers":
            mk = study["markers"].copy()
            for col in mk.columns:
                if col.startswith(("shoulder_", "elbow_", "wrist_")):
                    mk[col] = mk[col].round(MARKER_DECIMALS["position"])
                elif col.startswith("hand_r"):
                    mk[col] = mk[col].round(MARKER_DECIMALS["rotation"])
            out[name] = mk
        elif name in FILES:
            out[name] = study[name]
        else:
            raise ValueError(f"unknown table {name!r}; choose from {FILES}")
    return out


def export(directory, seed=DEFAULT_SEED, names=FILES):
    """Write the study's tables to ``directory`` as ``<name>.csv.gz``.

    Parameters
    ----------
    directory : str or path-like
        Created if missing.
    seed : int, default DEFAULT_SEED
    names : sequence of str, default FILES
        Which tables to write.

    Returns
    -------
    list of str
        The paths written.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     paths = export(tmp, names=("trials", "subjects"))
    ...     print([os.path.basename(p) for p in paths])
    ['trials.csv.gz', 'subjects.csv.gz']
    """
    os.makedirs(directory, exist_ok=True)
    paths = []
    for name, frame in tables(generate(seed), names).items():
        path = os.path.join(directory, f"{name}.csv.gz")
        frame.to_csv(
            path,
            index=False,
            float_format=FLOAT_FORMAT,
            lineterminator="\n",
            compression={"method": "gzip", "mtime": 0, "compresslevel": 6},
        )
        paths.append(path)
    return paths


def main(argv=None):
    """Command line: ``python -m orientreg.datasets.grasp.export DIRECTORY [--seed N] [--tables ...]``.

    Examples
    --------
    >>> import tempfile, contextlib, io
    >>> with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()):
    ...     rc = main([tmp, "--seed", "3", "--tables", "trials"])
    >>> rc
    0
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directory", help="output directory, e.g. datasets_synthetic/grasp")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--tables", nargs="+", choices=FILES, default=list(FILES), help="tables to write (default all)")
    args = parser.parse_args(argv)
    for path in export(args.directory, args.seed, args.tables):
        print(path)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
