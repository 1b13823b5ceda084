"""Map images read as brightness: PGM (P5 binary, P2 ascii; 8-bit) here, PNG and others via Pillow.

map_server maps are grey images; what a pixel means is :mod:`server.sim.mapserver`'s business.
This returns, per pixel, the brightness in [0, 1] and the opacity in [0, 1] (1 where the image has
no alpha channel), row 0 at the top as in the file::

    from hsoc.server.sim.mapimage import read_image
    img = read_image(Path("map.pgm"), "map.pgm")
    img.shade     # (H, W) float64: 0 black ... 1 white
    img.alpha     # (H, W) float64, or None without an alpha channel

PGM needs nothing but numpy. Other formats (PNG, ...) need Pillow; without it they are refused
with a clear error (it is not a dependency: map_saver writes PGM). 16-bit and float images are
refused: map files are 8-bit.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .mapworld import MAX_FILE_BYTES, read_capped
from .world import WorldError

#: Largest 8-bit sample value (PGM's maxval limit for one byte per sample).
MAX_8BIT = 255
#: No map image may have more pixels than this: 64 M, a 400 m square at 5 cm.
MAX_PIXELS = MAX_FILE_BYTES
_PGM_MAGICS = (b"P5", b"P2")


@dataclass(frozen=True)
class MapImage:
    """Brightness ``shade`` ``(H, W)`` in [0, 1] and, if the image has one, opacity ``alpha``
    ``(H, W)`` in [0, 1]; ``channels`` is what the file held (1 grey, 3 colour)."""

    shade: np.ndarray
    alpha: np.ndarray | None
    channels: int


def read_image(path: Path, label: str) -> MapImage:
    """Read a map image; raise WorldError naming ``label`` and what is wrong with it."""
    data = read_capped(path, label, gz=False)
    if data[:2] in _PGM_MAGICS:
        return _pgm(data, label)
    return _pillow(data, label)


def _pgm(data: bytes, label: str) -> MapImage:
    """A PGM's pixels: the header (magic, width, height, maxval; ``#`` comments), then the
    raster -- exactly width x height bytes (P5) or numbers (P2)."""
    magic = data[:2]
    pos = 2
    fields: list[int] = []
    while len(fields) < 3:
        while pos < len(data) and (data[pos : pos + 1].isspace() or data[pos : pos + 1] == b"#"):
            if data[pos : pos + 1] == b"#":
                end = data.find(b"\n", pos)
                pos = len(data) if end < 0 else end + 1
            else:
                pos += 1
        start = pos
        while pos < len(data) and data[pos : pos + 1].isdigit():
            pos += 1
        if pos == start:
            what = ("width", "height", "maxval")[len(fields)]
            got = data[start : start + 10]
            raise WorldError(f"{label}: PGM header: expected the {what}, got {got!r}")
        fields.append(int(data[start:pos]))
    width, height, maxval = fields
    if width < 1 or height < 1:
        raise WorldError(f"{label}: PGM header: the image is {width} x {height} pixels")
    if width * height > MAX_PIXELS:
        raise WorldError(f"{label}: {width} x {height} pixels is more than {MAX_PIXELS}: refused")
    if not 1 <= maxval <= MAX_8BIT:
        raise WorldError(
            f"{label}: PGM header: maxval {maxval} is not 1..{MAX_8BIT} (only 8-bit maps are read)"
        )
    n = width * height
    if magic == b"P5":
        if pos >= len(data) or not data[pos : pos + 1].isspace():
            raise WorldError(f"{label}: PGM header: no whitespace after maxval")
        raster = data[pos + 1 :]
        if len(raster) != n:
            raise WorldError(
                f"{label}: PGM size mismatch: the header says {width} x {height} = {n} pixels, "
                f"the file has {len(raster)} bytes of pixel data"
            )
        pixels = np.frombuffer(raster, dtype=np.uint8)
    else:
        text = b"\n".join(line.split(b"#", 1)[0] for line in data[pos:].split(b"\n"))
        tokens = text.split()
        if len(tokens) != n:
            raise WorldError(
                f"{label}: PGM size mismatch: the header says {width} x {height} = {n} pixels, "
                f"the file has {len(tokens)} values"
            )
        try:
            pixels = np.array([int(t) for t in tokens], dtype=np.int64)
        except ValueError:
            bad = next(t for t in tokens if not t.isdigit())
            raise WorldError(f"{label}: P2 pixel {bad!r} is not a number") from None
    if int(pixels.max()) > maxval:
        raise WorldError(f"{label}: a pixel value {int(pixels.max())} exceeds maxval {maxval}")
    shade = pixels.reshape(height, width).astype(np.float64) / maxval
    return MapImage(shade=shade, alpha=None, channels=1)


def _pillow(data: bytes, label: str) -> MapImage:
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError:
        raise WorldError(
            f"{label}: not a PGM; reading other image formats (PNG, ...) needs Pillow "
            "(pip install pillow), or save the map as PGM"
        ) from None
    im: Image.Image
    try:
        im = Image.open(io.BytesIO(data))
        w, h = im.size
        if w * h > MAX_PIXELS:
            raise WorldError(f"{label}: {w} x {h} pixels is more than {MAX_PIXELS}: refused")
        im.load()
    except (UnidentifiedImageError, OSError, ValueError, Image.DecompressionBombError) as e:
        raise WorldError(f"{label}: not an image Pillow can read: {e}") from None
    mode = im.mode
    if mode in ("1", "P", "PA", "LA", "L", "RGB", "RGBA"):
        if mode == "1":
            im = im.convert("L")
        elif mode in ("P", "PA"):
            im = im.convert("RGBA" if "transparency" in im.info or mode == "PA" else "RGB")
        arr = np.asarray(im, dtype=np.float64) / MAX_8BIT
    else:
        raise WorldError(
            f"{label}: image mode {mode} is not supported (only 8-bit grey or colour maps)"
        )
    if arr.ndim == 2:
        return MapImage(shade=arr, alpha=None, channels=1)
    bands = im.getbands()
    alpha = arr[:, :, bands.index("A")] if "A" in bands else None
    colour = [i for i, b in enumerate(bands) if b != "A"]
    shade = arr[:, :, colour].mean(axis=2)
    return MapImage(shade=shade, alpha=alpha, channels=len(colour))
