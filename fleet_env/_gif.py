"""An animated GIF written frame by frame as the frames are made: memory stays that of one frame.

``GifStream(path, delay_ms)``; ``add(frame)`` for each (H, W, 3) uint8 frame; ``close()``. Frames are mapped
to one fixed palette (:data:`PALETTE`: the renderer's colours first, then a 6 x 6 x 6 colour cube and a
grey ramp; no dithering), each encoded with Pillow's GIF encoder as it arrives
(``PIL.GifImagePlugin.getdata``) and appended to a temporary file beside ``path``, renamed onto ``path`` by
``close()``: an interrupted demo leaves the previous GIF as it was. A frame equal to the one before only
lengthens that one's delay (as Pillow's own writer merges them).
"""

from __future__ import annotations

import os
import struct
import tempfile
from pathlib import Path

import numpy as np


def _palette(first: list[tuple[int, int, int]]) -> list[tuple[int, int, int]]:
    cube = [(r, g, b) for r in range(0, 256, 51) for g in range(0, 256, 51) for b in range(0, 256, 51)]
    greys = [(v, v, v) for v in range(8, 256, 8)]
    colours = list(dict.fromkeys(first + cube + greys))[:256]
    return colours + [(0, 0, 0)] * (256 - len(colours))


#: the longest delay one GIF frame can hold [1/100 s] (a 16-bit field)
MAX_DELAY = 65535


class GifStream:
    def __init__(self, path: str | Path, delay_ms: int, colours: list[tuple[int, int, int]] = ()):
        from PIL import Image

        self.path, self.delay = Path(path), max(2, int(round(delay_ms / 10)))  # GIF delays are in 1/100 s
        if self.delay > MAX_DELAY:
            raise ValueError(f"a GIF frame shows for at most {MAX_DELAY / 100:.0f} s, asked for {delay_ms / 1000:.1f} s")
        self._pal = Image.new("P", (1, 1))
        self._pal.putpalette([c for rgb in _palette(list(colours)) for c in rgb])
        fd, self._tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        self._fh = os.fdopen(fd, "wb")
        self._held = None  # (encoded frame, delay): written once the next frame differs
        self._last = None
        self.frames = 0
        self._size = None

    def add(self, frame: np.ndarray) -> None:
        from PIL import GifImagePlugin, Image

        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if self._last is not None and np.array_equal(frame, self._last):
            if self._held[1] + self.delay <= MAX_DELAY:
                self._held = (self._held[0], self._held[1] + self.delay)
            else:  # the delay field is 16 bits: the same frame again
                data = self._held[0]
                self._flush()
                self._held = (data, self.delay)
            return
        if self._size is None:
            self._size = (frame.shape[1], frame.shape[0])
            self._header()
        elif (frame.shape[1], frame.shape[0]) != self._size:
            raise ValueError(f"frame of size {frame.shape[1]}x{frame.shape[0]}, the GIF's is {self._size[0]}x{self._size[1]}")
        self._flush()
        im = Image.fromarray(frame, "RGB").quantize(palette=self._pal, dither=Image.Dither.NONE)
        data = b"".join(GifImagePlugin.getdata(im, include_color_table=False))
        self._held, self._last = (data, self.delay), frame
        self.frames += 1

    def _header(self) -> None:
        w, h = self._size
        pal = bytes(self._pal.getpalette()[: 3 * 256])
        self._fh.write(b"GIF89a" + struct.pack("<HHBBB", w, h, 0xF7, 0, 0) + pal)  # a global table of 256 colours
        self._fh.write(b"!\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00")  # loop for ever

    def _flush(self) -> None:
        if self._held is not None:
            data, delay = self._held
            self._fh.write(b"!\xf9\x04\x00" + struct.pack("<H", delay) + b"\x00\x00")  # graphic control: the delay
            self._fh.write(data)
            self._held = None

    def close(self) -> Path:
        """Finish the file and rename it onto ``path``; returns ``path``."""
        self._flush()
        self._fh.write(b";")
        self._fh.close()
        os.chmod(self._tmp, 0o644)
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the temporary file (an interrupted demo): ``path`` is left as it was."""
        self._fh.close()
        Path(self._tmp).unlink(missing_ok=True)

