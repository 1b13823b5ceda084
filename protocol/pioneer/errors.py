"""The one error type of the Pioneer wire protocol."""

from __future__ import annotations

from ..errors import ProtocolError


class PioneerError(ProtocolError):
    """Bytes that are not a valid Pioneer packet, or a value that cannot be encoded as one.

    Messages say what was wrong, where (packet type, field, offset) and what was expected.
    """
