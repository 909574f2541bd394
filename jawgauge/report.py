"""A step's result that reads as the JSON document it writes.

Examples
--------
>>> r = JsonReport({"format": "x/1", "verdict": "none"})
>>> r["verdict"], r.to_json()
('none', {'format': 'x/1', 'verdict': 'none'})
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

__all__ = ["JsonReport", "Unpacks"]


@dataclass(frozen=True, eq=False)
class JsonReport(Mapping):
    """A frozen result whose ``report`` is its documented JSON format (docs/*.md).

    It reads as that document (``result["key"]``, a read-only mapping) so
    existing readers keep working; :meth:`to_json` is what the step writes.
    Steps subclass it and add typed fields for what is not JSON (arrays,
    models) and properties for what readers used to dig out by hand.
    """

    report: dict

    def __getitem__(self, key):
        return self.report[key]

    def __iter__(self):
        return iter(self.report)

    def __len__(self) -> int:
        return len(self.report)

    def to_json(self) -> dict:
        """The JSON document (a shallow copy of ``report``)."""
        return dict(self.report)

    def with_entries(self, **entries):
        """The same result with these document entries set (an existing key keeps its place): never changed in place.

        >>> JsonReport({"a": 1}).with_entries(b=2).to_json()
        {'a': 1, 'b': 2}
        """
        return replace(self, report={**self.report, **entries})


class Unpacks:
    """For a frozen dataclass result that still unpacks as the tuple its step returned before it had a type: its fields, in order.

    >>> @dataclass(frozen=True)
    ... class Pair(Unpacks):
    ...     model: str
    ...     report: dict
    >>> model, report = Pair("m", {})
    >>> model
    'm'
    """

    def __iter__(self):
        return iter(tuple(getattr(self, f.name) for f in fields(self)))
