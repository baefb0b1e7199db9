"""The extrapolation check of every prediction entry point: on, off, and the decorator.

Private: :func:`checked` decorates the prediction entry points of the results
(:mod:`orientreg.results`, :mod:`orientreg.mixed`, :mod:`orientreg.spherical`)
and of :class:`~orientreg.predictor.TrajectoryModel`; :func:`unchecked` is
public as :func:`orientreg.extrapolation.unchecked`.  What the check computes
is :mod:`orientreg.extrapolation` (run by
:class:`orientreg._base.PredictionChecks`); this module only knows whether it
runs, so that it imports nothing of the package.
"""

import contextlib
import contextvars
import functools
import inspect
import re

__all__ = ["unchecked", "checked"]

_CHECKING = contextvars.ContextVar("orientreg_extrapolation_checking", default=False)


@contextlib.contextmanager
def unchecked():
    """Context manager: prediction entry points inside do not check extrapolation.

    For code that predicts held-out rows to *measure* a model (cross-validation,
    coverage studies), where rows beyond the training folds are the point.

    Examples
    --------
    >>> import pandas as pd
    >>> res = _example_results()
    >>> with unchecked():
    ...     res.predict(pd.DataFrame({"g": ["a"]})).shape
    (1, 1, 3)
    """
    token = _CHECKING.set(True)
    try:
        yield
    finally:
        _CHECKING.reset(token)


def checked(method):
    """Decorate a prediction entry point ``method(self, exog, ...)``.

    Adds the keyword ``check_extrapolation=True``: before the call,
    ``self._check_extrapolation(exog)`` warns of rows beyond the data and of
    predictions beyond the distortion radius.  Calls made inside the
    entry point (``prediction_band`` calling ``predict``, a TrajectoryModel
    calling its shape results) are not checked again.
    """
    sig = inspect.signature(method)
    params = list(sig.parameters.values())
    kw = inspect.Parameter("check_extrapolation", inspect.Parameter.KEYWORD_ONLY, default=True)
    if params and params[-1].kind == inspect.Parameter.VAR_KEYWORD:
        params.insert(len(params) - 1, kw)
    else:
        params.append(kw)

    @functools.wraps(method)
    def wrapper(self, *args, check_extrapolation=True, **kwargs):
        if _CHECKING.get():
            return method(self, *args, **kwargs)
        exog = args[0] if args else kwargs.get("exog")
        with unchecked():
            if check_extrapolation and exog is not None:
                self._check_extrapolation(exog)
            out = method(self, *args, **kwargs)
            if check_extrapolation and exog is not None:
                self._check_output(method.__name__, exog, out, args, kwargs)
        return out

    wrapper.__signature__ = sig.replace(parameters=params)
    wrapper.__doc__ = _document_keyword(method.__doc__)
    return wrapper


_KEYWORD_DOC = """check_extrapolation : bool, default True
    Warn (:class:`~orientreg.extrapolation.ExtrapolationWarning`) of rows beyond
    the training data and (:class:`~orientreg.extrapolation.DistortionWarning`) of
    predictions beyond the distortion radius; see :mod:`orientreg.extrapolation`."""


def _document_keyword(doc):
    """``doc`` with the ``check_extrapolation`` entry at the end of its Parameters section."""
    if not doc:
        return doc
    match = re.search(r"\n([ \t]*)Returns\n[ \t]*-+\n", doc)
    if match is None or "Parameters" not in doc[:match.start()]:
        return doc
    indent = match.group(1)
    entry = "\n".join(indent + line for line in _KEYWORD_DOC.splitlines())
    head = doc[:match.start()]
    return head + ("" if head.endswith("\n") else "\n") + entry + "\n" + doc[match.start():]
