"""Markdown reports from Jinja2 templates (outputs/templates/, beside page.html): the prose and the tables'
layout in the template, every number formatted by the report's own code before it goes in."""

from functools import lru_cache

from neuralpd.outputs.html_page import TEMPLATES


@lru_cache(maxsize=1)
def _environment():
    from jinja2 import Environment, FileSystemLoader, StrictUndefined

    # a block tag's own line leaves no trace in the text (trim_blocks, lstrip_blocks); a name the report did
    # not pass is an error, not an empty string (StrictUndefined)
    return Environment(
        loader=FileSystemLoader(TEMPLATES),
        autoescape=False,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        undefined=StrictUndefined,
    )


def render(template: str, **context) -> str:
    """The Markdown text of `template` (a file in outputs/templates/) with the context's values."""
    return _environment().get_template(template).render(**context)
