"""Synthetic grasp study with the design of Faraway & Choe (2009); see :func:`load`."""

from orientreg.datasets.grasp.data import (
    COPYRIGHT,
    DESCRLONG,
    DESCRSHORT,
    NOTE,
    SOURCE,
    TITLE,
    load,
)
from orientreg.datasets.grasp.generator import DEFAULT_SEED, generate

__all__ = ["load", "generate", "DEFAULT_SEED", "TITLE", "SOURCE", "DESCRSHORT", "DESCRLONG", "NOTE", "COPYRIGHT"]
