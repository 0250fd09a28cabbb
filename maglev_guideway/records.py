"""Building a frozen dataclass instance on a per-step hot path.

A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__`` (the frozen
guard), a few µs for a record of ten fields; the coupled step builds several such records a step
(the rail prediction, the strong step's result, the EMS outputs, the rail forecast).
:func:`frozen_record` makes the same object (same class, same fields, still frozen against later
assignment) with its fields set in one ``__dict__`` update. The caller passes every field: there
are no defaults and no ``__post_init__`` here, so it serves only records built whole by this
package's own code.
"""
from __future__ import annotations

from typing import Any, TypeVar

T = TypeVar("T")


def frozen_record(cls: type[T], /, **fields: Any) -> T:
    """``cls(**fields)`` for a frozen dataclass ``cls`` without ``__slots__`` or
    ``__post_init__``, every field given: the same object, its fields set in one update."""
    record = object.__new__(cls)
    record.__dict__.update(fields)
    return record
