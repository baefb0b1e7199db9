"""Display written once: ``_repr_html_`` and ``__str__`` from ``summary()``.

As linearmodels' ``shared/base.py`` (``_SummaryStr``): every object with a
``summary()`` that returns a statsmodels ``Summary`` shows that summary as
text (``print``) and in notebooks (HTML).  Internal to orientreg.
"""


class SummaryDisplay:
    """Mixin: ``str(obj)`` is ``obj.summary().as_text()``, notebooks show ``as_html()``."""

    def _repr_html_(self):
        return self.summary().as_html()

    def __str__(self):
        return self.summary().as_text()
