"""The one HTML shell of every report page (compare, sweep, tune, sim2real, paper): a Jinja2 template,
outputs/templates/page.html, into which each report puts its title, its body and its figures inline."""

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

TEMPLATES = Path(__file__).parent / "templates"


@dataclass(frozen=True)
class Figure:
    svg: str  # the <svg> element, inline
    caption: str


@lru_cache(maxsize=1)
def _template():
    from jinja2 import Environment, FileSystemLoader, select_autoescape

    env = Environment(
        loader=FileSystemLoader(TEMPLATES), autoescape=select_autoescape(["html"]), keep_trailing_newline=True
    )
    return env.get_template("page.html")


def inline_svg(path: Path) -> str:
    """An SVG file's <svg> element (its XML prologue dropped), to put in a page."""
    text = Path(path).read_text()
    return text[text.index("<svg") :]


def figure(path: Path, caption: str = "") -> Figure:
    return Figure(inline_svg(path), caption)


def page(title: str, body: str, figures: list[Figure] = (), heading: str | None = None, width: int = 1100) -> str:
    """A whole page: `body` is trusted HTML (the report's own, already escaped), `title`, `heading` and
    captions are text (escaped here)."""
    return _template().render(title=title, heading=heading, body=body, figures=list(figures), width=width)
