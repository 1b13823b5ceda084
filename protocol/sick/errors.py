"""The one error type of the SICK LMS/PLS telegram protocol."""

from __future__ import annotations

from ..errors import ProtocolError


class SickError(ProtocolError):
    """Bytes that are not a valid SICK telegram, or a value that cannot be encoded as one.

    Messages say what was wrong, where (command code, field, offset) and what was expected.
    """
