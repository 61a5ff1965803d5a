"""The README's tables of kinds are the registries' (neuralpd plugins --markdown), not a copy by hand."""

from pathlib import Path

from neuralpd.kinds import kinds_markdown

README = Path(__file__).resolve().parents[2] / "README.md"


def test_readme_kinds_tables_come_from_the_registries():
    text = README.read_text()
    start = text.index("<!-- kinds: neuralpd plugins --markdown -->\n") + len(
        "<!-- kinds: neuralpd plugins --markdown -->\n"
    )
    end = text.index("<!-- /kinds -->")
    assert text[start:end] == kinds_markdown(), "run `neuralpd plugins --markdown` and paste it into the README"
