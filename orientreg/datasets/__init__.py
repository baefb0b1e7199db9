"""Datasets shipped with orientreg, in the style of :mod:`statsmodels.datasets`.

Each dataset is a module with a ``load()`` function returning a
:class:`Dataset` and the description strings ``TITLE``, ``SOURCE``,
``DESCRSHORT``, ``DESCRLONG``, ``NOTE`` and ``COPYRIGHT``.

- :mod:`orientreg.datasets.grasp`: a synthetic grasp study with the design of
  Faraway & Choe (2009), calibrated to their Table 1.
- :mod:`orientreg.datasets.wheelchair`: a real motion-capture recording of
  racing wheelchair propulsion (kineticstoolkit sample, Apache 2.0; needs
  the ``c3d`` extra).

Examples
--------
>>> from orientreg import datasets
>>> data = datasets.grasp.load()
>>> data.trials.shape[0]
1088
"""

from orientreg.datasets.dataset import Dataset
from orientreg.datasets import grasp, wheelchair

__all__ = ["Dataset", "grasp", "wheelchair"]
