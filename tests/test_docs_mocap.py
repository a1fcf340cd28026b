"""docs/mocap.md says what the code does: its naming-scheme table is the code's."""

from __future__ import annotations

from pathlib import Path

from core.retarget.schemes import schemes_markdown

DOC = Path(__file__).resolve().parents[1] / "docs" / "mocap.md"


def test_the_naming_scheme_table_is_the_codes():
    text = DOC.read_text()
    start = text.index("tests/test_docs_mocap.py keeps it equal -->\n") + len(
        "tests/test_docs_mocap.py keeps it equal -->\n"
    )
    end = text.index("<!-- end of the generated table -->")
    assert text[start:end] == schemes_markdown(), (
        "docs/mocap.md's table differs from core.retarget.schemes: paste schemes_markdown()"
    )
