"""The :class:`Dataset` container returned by every ``load()``."""

__all__ = ["Dataset"]


class Dataset(dict):
    """A dictionary whose items are also attributes, as in statsmodels.

    Parameters
    ----------
    **kwargs
        The dataset's items: DataFrames (``trials``, ...) and description
        strings (``TITLE``, ``NOTE``, ...).

    Examples
    --------
    >>> import pandas as pd
    >>> ds = Dataset(data=pd.DataFrame({"x": [1, 2]}), TITLE="Two numbers")
    >>> ds.TITLE, ds["data"].shape
    ('Two numbers', (2, 1))
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(f"Dataset has no item {name!r}; items: {sorted(self)}") from None

    def __setattr__(self, name, value):
        self[name] = value

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(self))

    def __repr__(self):
        title = self.get("TITLE", "Dataset")
        parts = []
        for key, value in self.items():
            shape = getattr(value, "shape", None)
            if shape is not None:
                parts.append(f"{key} {shape}")
        return f"<Dataset {title!r}: " + ", ".join(parts) + ">"
