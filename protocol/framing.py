"""What the serial framers share: a byte buffer, the error counters, ``feed`` and ``flush``.

:class:`~protocol.pioneer.stream.PioneerStream` and :class:`~protocol.sick.stream.SickStream`
hunt for different headers and check different checksums, but they keep the same books: every
byte in (``bytes_in``), every byte not in a returned item (``garbage_bytes``), candidates
rejected for their length (``length_errors``), their checksum (``checksum_errors``) or for
ending with the data (``truncated``), frames that check out but do not decode
(``decode_errors``), and the last problem in words (``last_error``). A subclass implements
``_parse(final)`` (consume ``_buf``, return the items) and ``_counts()`` (its own item
counters, listed in :meth:`FrameStream.stats` after ``bytes_in``).
"""

from __future__ import annotations

from typing import Generic, TypeVar

ItemT = TypeVar("ItemT")
RawT = TypeVar("RawT")


class FrameStream(Generic[ItemT]):
    """Incremental framer base: bytes in, items out; ``feed`` never raises."""

    def __init__(self, *, decode: bool = True) -> None:
        self.decode = decode
        self._buf = bytearray()
        self.bytes_in = 0
        self.checksum_errors = 0
        self.length_errors = 0
        self.truncated = 0
        self.decode_errors = 0
        self.garbage_bytes = 0
        self.last_error: str | None = None

    @property
    def pending(self) -> int:
        """Bytes held back: a possible frame start not yet complete."""
        return len(self._buf)

    def feed(self, data: bytes | bytearray | memoryview) -> list[ItemT]:
        """Add bytes; return the items completed by them, in order."""
        self._buf += data
        self.bytes_in += len(data)
        return self._parse(final=False)

    def flush(self) -> list[ItemT]:
        """End of data (or an idle line): drop an incomplete frame start and return what the
        bytes after it still hold. The buffer is empty afterwards."""
        return self._parse(final=True)

    def stats(self) -> dict[str, int]:
        """``bytes_in``, the subclass's item counters, the error counters and ``pending``."""
        return {
            "bytes_in": self.bytes_in,
            **self._counts(),
            "checksum_errors": self.checksum_errors,
            "length_errors": self.length_errors,
            "truncated": self.truncated,
            "decode_errors": self.decode_errors,
            "garbage_bytes": self.garbage_bytes,
            "pending": self.pending,
        }

    # ------------------------------------------------------------ for subclasses

    def _parse(self, final: bool) -> list[ItemT]:
        raise NotImplementedError

    def _counts(self) -> dict[str, int]:
        return {}

    def _reject(self, counter: str, message: str) -> None:
        """A candidate frame fails: count it in ``counter``; its first byte is garbage."""
        setattr(self, counter, getattr(self, counter) + 1)
        self.garbage_bytes += 1
        self.last_error = message

    def _undecodable(self, raw: RawT, error: Exception) -> RawT:
        """A frame that checks out but does not decode: counted, and returned as it came."""
        self.decode_errors += 1
        self.last_error = str(error)
        return raw
