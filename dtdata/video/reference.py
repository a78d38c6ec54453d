"""The reference frame as an image, optionally with a labelled pixel grid.

Example:
    >>> import numpy as np, tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "ref.png"
    >>> write_reference_image(p, np.zeros((90, 160, 3), np.uint8), grid=50)
    >>> p.is_file()
    True
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from dtdata.errors import OutputError

__all__ = ["draw_grid", "write_reference_image"]


def draw_grid(image: np.ndarray, step: int) -> np.ndarray:
    """A copy of ``image`` with lines every ``step`` pixels, labelled with their coordinate."""
    img = image.copy()
    h, w = img.shape[:2]
    k = max(1.0, w / 1920.0)
    for x in range(0, w, step):
        cv2.line(img, (x, 0), (x, h - 1), (0, 255, 255), 1)
        cv2.putText(img, str(x), (x + 2, int(14 * k)), cv2.FONT_HERSHEY_SIMPLEX, 0.4 * k, (0, 255, 255), 1, cv2.LINE_AA)
    for y in range(0, h, step):
        cv2.line(img, (0, y), (w - 1, y), (0, 255, 255), 1)
        cv2.putText(img, str(y), (2, y - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.4 * k, (0, 255, 255), 1, cv2.LINE_AA)
    return img


def write_reference_image(path: str | Path, image: np.ndarray, grid: int | None = None) -> None:
    """Write ``image`` (BGR) to ``path``, with a pixel grid every ``grid`` pixels if given.

    Raises:
        OutputError: The file cannot be written (unknown extension, no permission).
    """
    path = Path(path)
    img = draw_grid(image, grid) if grid else image
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        ok = cv2.imwrite(str(tmp), img)
    except cv2.error:
        ok = False
    if not ok:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"{path}: cannot write the image; expected a writable .png or .jpg path")
    tmp.replace(path)
