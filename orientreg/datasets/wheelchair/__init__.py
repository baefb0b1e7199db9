"""Real recording: hand orientation in wheelchair propulsion; see :func:`load`."""

from orientreg.datasets.wheelchair.data import (
    CLUSTERS,
    COPYRIGHT,
    DESCRLONG,
    DESCRSHORT,
    NOTE,
    SOURCE,
    TITLE,
    load,
    path,
)

__all__ = ["load", "path", "CLUSTERS", "TITLE", "SOURCE", "DESCRSHORT", "DESCRLONG", "NOTE",
           "COPYRIGHT"]
