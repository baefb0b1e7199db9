"""Formula text built from user-supplied names.

patsy evaluates the factors of a formula as Python expressions, so a column
name pasted into formula text is code: ``C(__import__('os').system('...'))``
runs.  Every place that turns a name into formula text goes through
:func:`quote_name`.
"""

import keyword

__all__ = ["quote_name"]


def quote_name(name: str) -> str:
    """The formula text that refers to the column ``name`` and does nothing else.

    A plain Python identifier (not a keyword) is returned as it is: patsy
    reads it as a variable lookup.  Anything else (spaces, dots, dashes,
    quotes, backslashes, keywords such as ``class``, leading digits, text
    that would run as code) becomes patsy's ``Q("...")``, whose argument is a
    Python string literal: ``Q`` looks the column up by that exact name and
    the text is never evaluated.

    patsy looks names up in the data before its own functions, so a column
    named like a function the formula calls (``C``, ``Q``, ``I``) hides that
    function whether quoted or not; rename such a column.

    Parameters
    ----------
    name : str
        A column name.

    Returns
    -------
    str
        Formula text, such as ``subject`` or ``Q("subject id")``.

    Raises
    ------
    ValueError
        ``name`` is not a string, or is empty.

    Examples
    --------
    >>> quote_name("subject")
    'subject'
    >>> print(quote_name("subject id"), quote_name("class"), quote_name('say "hi"'))
    Q("subject id") Q("class") Q("say \\"hi\\"")
    >>> print(quote_name("__import__('os').getcwd()"))
    Q("__import__('os').getcwd()")
    """
    if not isinstance(name, str):
        raise ValueError(f"a column name in a formula must be a string; got {name!r}")
    if not name:
        raise ValueError("a column name in a formula must not be empty")
    if name.isidentifier() and not keyword.iskeyword(name) and name.isascii():
        return name
    # repr gives a valid literal with backslashes, control characters and its
    # own quote escaped; switch to double quotes, escaping those.
    literal = repr(name)
    body = literal[1:-1]
    if literal[0] == "'":
        body = body.replace('"', '\\"')
    return f'Q("{body}")'
