"""The one error type the API turns into a response: a 4xx status and a message."""

from __future__ import annotations


class ApiError(Exception):
    """A request that cannot be done; ``status`` is the HTTP status to answer with."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
