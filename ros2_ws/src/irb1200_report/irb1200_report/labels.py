"""A figure's title, caption and task, as the report's files carry them: each PNG in its own
text chunks ("Title", "Description", "Task", written by `figures.save`), the GIF, which has
no metadata to carry them, in ANIMATION. No matplotlib here: the page reads them in the
process that computed the metrics.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

# file, title, caption of the GIF
ANIMATION = (
    "14_mission.gif",
    "Mission animation",
    "The whole mission replayed: the arm as a stick figure, the workpiece, and the tool path so far, coloured by task.",
)


class FigureText(NamedTuple):
    title: str
    caption: str
    task: str  # whose section of the page shows it; "": the whole mission's


def figure_text(path: Path) -> FigureText:
    """A figure's title, caption and task: from the PNG's metadata (the GIF's: ANIMATION), else its name."""
    path = Path(path)
    if path.suffix.lower() == ".png":
        try:
            from PIL import Image

            with Image.open(path) as img:
                # the text chunks before the image data (where `figures.save` writes them) need no decoding
                text = img.info if "Title" in img.info else getattr(img, "text", {}) or {}
            if text.get("Title"):
                return FigureText(text["Title"], text.get("Description", ""), text.get("Task", ""))
        except OSError:
            pass
    if path.name == ANIMATION[0]:
        return FigureText(*ANIMATION[1:], task="")
    return FigureText(path.stem.replace("_", " "), "", "")
