"""The figure formats a command may write (its --formats option)."""

from __future__ import annotations

from .errors import ShimmyInputError

FIGURE_FORMATS = ("png", "pdf", "svg")  # what --formats may ask for
DEFAULT_FORMATS = ("png",)  # a PDF costs 0.2-0.4 s more a figure: asked for with --formats png,pdf


def figure_formats(asked, option: str = "--formats") -> tuple[str, ...]:
    """The formats of a comma-separated list such as "png,pdf", or of a sequence of names
    (each once, in the order given); an unknown or empty one is refused naming it."""
    text = asked if isinstance(asked, str) else ",".join(map(str, asked))
    asked = [f.strip().lower().lstrip(".") for f in text.split(",")]
    wrong = [f for f in asked if f not in FIGURE_FORMATS]
    if wrong or not asked:
        raise ShimmyInputError(f"{option} {text!r}: each format must be one of {', '.join(FIGURE_FORMATS)} (comma-separated)")
    return tuple(dict.fromkeys(asked))
