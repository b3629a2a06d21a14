"""Typed exceptions of the flight API.

The C++ core never throws: it returns a status code. The bindings turn a non-ok status into
:class:`InputError`, and Python-side validation raises the same type, so callers catch one class.
"""

from flight import _core

#: Bad input to the flight core (``ValueError`` subclass). The message names the field and its
#: allowed range.
InputError = _core.InputError

__all__ = ["InputError"]
