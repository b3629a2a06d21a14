"""Checks shared by the figure tests: a PNG that is valid, decodes and is not blank."""

from __future__ import annotations

from pathlib import Path

from matplotlib.image import imread
from PIL import Image

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def assert_valid_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.format == "PNG" and im.width >= 400 and im.height >= 200
    pixels = imread(path)  # decodes the whole image
    assert pixels.ndim == 3 and float(pixels[..., :3].std()) > 0.01, f"{path} looks blank"
