"""Progress lines on stderr for long calls (``progress=True``), standard library only."""

import sys
import time

__all__ = ["progress"]


def progress(enabled, label):
    """A function ``say(message)`` printing ``orientreg: <label>: <message> [t s]`` on stderr.

    Parameters
    ----------
    enabled : bool
        False gives a function that prints nothing (the default of every
        ``progress=`` argument).
    label : str
        The call reporting (``"error_table"``, ``"simulate"``, ...).

    Returns
    -------
    callable
        ``say(message)``; the time is seconds since :func:`progress` was called.

    Examples
    --------
    >>> import contextlib, io
    >>> buf = io.StringIO()
    >>> with contextlib.redirect_stderr(buf):
    ...     say = progress(True, "error_table")
    ...     say("residual curves")
    >>> buf.getvalue()
    'orientreg: error_table: residual curves [0.0 s]\\n'
    >>> progress(False, "x")("nothing")
    """
    start = time.perf_counter()

    def say(message):
        if enabled:
            print(f"orientreg: {label}: {message} [{time.perf_counter() - start:.1f} s]",
                  file=sys.stderr, flush=True)

    return say
