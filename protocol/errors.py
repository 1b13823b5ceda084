"""The one error type of the protocol layer.

Every decoder in :mod:`protocol` turns bad input -- garbage bytes, wrong types, missing fields,
out-of-range values, an unknown protocol version -- into :class:`ProtocolError` with a message a
person can act on. Callers catch this one type, count it, log it and carry on.
"""


class ProtocolError(ValueError):
    """A packet could not be decoded or validated."""
