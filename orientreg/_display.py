"""Display written once: ``_repr_html_`` and ``__str__`` from two hooks.

As linearmodels' ``shared/base.py`` (``_SummaryStr``): every object with a
``summary()`` that returns a statsmodels ``Summary`` shows that summary as
text (``print``) and in notebooks (HTML); objects that show something else
(a table, a report) give the two texts.  Internal to orientreg: the one
module that defines ``_repr_html_``.
"""


class Display:
    """Mixin: ``str(obj)`` is ``obj._text()``, notebooks show ``obj._html()``."""

    def _repr_html_(self):
        return self._html()

    def __str__(self):
        return self._text()


class SummaryDisplay(Display):
    """Mixin: ``str(obj)`` is ``obj.summary().as_text()``, notebooks show ``as_html()``."""

    def _text(self):
        return self.summary().as_text()

    def _html(self):
        return self.summary().as_html()


class FrameDisplay(Display):
    """Mixin: the object's ``table`` (a pandas DataFrame) as text and as HTML."""

    def _text(self):
        return self.table.to_string()

    def _html(self):
        return self.table.to_html()

    def __repr__(self):
        return self._text()
