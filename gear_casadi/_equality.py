"""Value equality for the result objects (frozen dataclasses holding numpy arrays).

The ``__eq__`` a dataclass generates compares the tuples of fields, which calls ``bool()`` on
an element-wise array comparison and raises "The truth value of an array with more than one
element is ambiguous".  Result classes are therefore declared
``@dataclass(frozen=True, eq=False)`` and inherit :class:`ValueEquality`, whose ``__eq__``
compares field by field with :func:`values_equal`.
"""

from __future__ import annotations

import dataclasses
import numbers
from typing import Any, Mapping

import numpy as np

__all__ = ["ValueEquality", "values_equal"]


def values_equal(a: Any, b: Any) -> bool:
    """Whether two field values are equal, never raising.

    Takes any two values.  Arrays are equal when both are arrays of the same shape with equal
    elements, NaN equal to NaN (NaN marks "not computed" in the results, and a result
    equals its copy); numbers likewise (NaN equals NaN); tuples and lists (of the same type)
    and mappings element by element; anything else by ``==``.  Returns a bool.
    """
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)) or a.shape != b.shape:
            return False
        try:
            return bool(np.array_equal(a, b, equal_nan=True))
        except TypeError:  # equal_nan needs a numeric dtype (strings, objects)
            return bool(np.array_equal(a, b))
    if isinstance(a, numbers.Number) and isinstance(b, numbers.Number):
        if a == b:
            return True
        try:
            return bool(np.isnan(a) and np.isnan(b))
        except TypeError:
            return False
    if isinstance(a, (tuple, list)) or isinstance(b, (tuple, list)):
        return (type(a) is type(b) and len(a) == len(b)
                and all(values_equal(x, y) for x, y in zip(a, b)))
    if isinstance(a, Mapping) or isinstance(b, Mapping):
        return (isinstance(a, Mapping) and isinstance(b, Mapping) and a.keys() == b.keys()
                and all(values_equal(a[k], b[k]) for k in a))
    try:
        result = a == b
        if isinstance(result, np.ndarray):
            return bool(result.all())
        return bool(result)
    except (TypeError, ValueError):
        return False


class ValueEquality:
    """Mixin: ``==`` compares every dataclass field with :func:`values_equal`.

    Two results are equal when they are of the same class and every field is equal; a
    comparison with anything else is False (``NotImplemented`` to Python).  Results are not
    hashable: their arrays are mutable, so a hash could not stay consistent with ``==``.
    """

    __hash__ = None  # type: ignore[assignment]

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return all(values_equal(getattr(self, f.name), getattr(other, f.name))
                   for f in dataclasses.fields(self))
