"""Real recording: one person propelling a racing wheelchair (optical motion capture)."""

from pathlib import Path

from orientreg.datasets.dataset import Dataset

__all__ = ["load", "path", "CLUSTERS", "TITLE", "SOURCE", "DESCRSHORT", "DESCRLONG", "NOTE",
           "COPYRIGHT"]

FILENAME = "kinematics_racing_propulsion.c3d"

TITLE = "Racing wheelchair propulsion (kineticstoolkit sample recording)"

SOURCE = """
The sample data of the kineticstoolkit project by Felix Chenier
(https://github.com/felixchenier/kineticstoolkit, file
kinematics_racing_propulsion.c3d), distributed under the Apache License 2.0.
The file is shipped unchanged; the project's LICENSE.txt and NOTICE.txt are
kept beside it in orientreg/datasets/wheelchair/.
"""

DESCRSHORT = "Hand-in-forearm orientation over about 19 push cycles per side of a racing wheelchair."

DESCRLONG = """
One person propels a racing wheelchair for 10 s, recorded by optical motion
capture at 70 Hz (700 frames), positions in metres, 41 markers.  Rigid
3-marker clusters sit on the upper arm (ArmL1-3, ArmR1-3), the forearm
(ForearmL1-3, ForearmR1-3) and the hand (GloveL1-3, GloveR1-3), plus lateral
epicondyles, scapula, head, sternum and wheelchair markers.  A few frames have
gaps (NaN) on each side.  The hand's orientation relative to the forearm
swings through about 0 to 120 degrees in every cycle: each push cycle of
either hand is a trial, ``side`` the grouping factor, the cycles of one side
its replicates (docs/realdata.rst, docs/examples/wheelchair.py).
"""

NOTE = """::

    Number of frames  - 700 at 70 Hz (10 s)
    Number of markers - 41

    markers  : frame, time (s), marker (Categorical, file order), x, y, z (m),
               as returned by orientreg.io.read_c3d; attrs rate, units,
               n_frames, first_frame, labels, path
    path     : the C3D file inside the installed package (str)
    clusters : {"L": (forearm markers, hand markers), "R": (...)}, the
               rigid clusters of orientreg.cycles.cluster_orientation

Needs the optional reader ezc3d (pip install "orientreg[c3d]").
"""

COPYRIGHT = """Copyright Felix Chenier, the kineticstoolkit project; Apache License 2.0
(see LICENSE.txt and NOTICE.txt beside the data file).  Shipped unchanged."""

#: side -> (forearm cluster, hand cluster), three markers each
CLUSTERS = {
    "L": (("ForearmL1", "ForearmL2", "ForearmL3"), ("GloveL1", "GloveL2", "GloveL3")),
    "R": (("ForearmR1", "ForearmR2", "ForearmR3"), ("GloveR1", "GloveR2", "GloveR3")),
}


def path():
    """The path of the shipped C3D file (for :func:`orientreg.io.read_c3d` or the CLI).

    Returns
    -------
    str

    Examples
    --------
    >>> from orientreg.datasets import wheelchair
    >>> wheelchair.path().endswith("kinematics_racing_propulsion.c3d")
    True
    """
    return str(Path(__file__).resolve().with_name(FILENAME))


def load(markers=None):
    """Load the wheelchair propulsion recording.

    Parameters
    ----------
    markers : sequence of str, optional
        Marker labels to read (default all 41), as in
        :func:`orientreg.io.read_c3d`.

    Returns
    -------
    Dataset
        With items ``markers`` (the long marker table of
        :func:`orientreg.io.read_c3d`), ``path`` (the C3D file), ``clusters``
        (:data:`CLUSTERS`) and the strings ``TITLE``, ``SOURCE``,
        ``DESCRSHORT``, ``DESCRLONG``, ``NOTE``, ``COPYRIGHT``.

    Raises
    ------
    ImportError
        If the optional reader ezc3d is not installed.

    Examples
    --------
    >>> from orientreg.datasets import wheelchair
    >>> data = wheelchair.load()
    >>> data.markers.attrs["n_frames"], data.markers["marker"].nunique()
    (700, 41)
    >>> "Apache" in data.COPYRIGHT
    True
    """
    from orientreg.io import read_c3d

    file = path()
    return Dataset(
        markers=read_c3d(file, markers=markers),
        path=file,
        clusters={k: tuple(map(list, v)) for k, v in CLUSTERS.items()},
        TITLE=TITLE,
        SOURCE=SOURCE,
        DESCRSHORT=DESCRSHORT,
        DESCRLONG=DESCRLONG,
        NOTE=NOTE,
        COPYRIGHT=COPYRIGHT,
    )
