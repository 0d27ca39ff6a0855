"""Errors raised by the wire contract."""

from __future__ import annotations


class DecodeError(ValueError):
    """A message on the wire is malformed; ``field`` names the offending field path."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


class EncodeError(ValueError):
    """A message cannot be put on the wire because a field violates its schema."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason
