"""reloc/evaluation/html.py: the static report page."""

from reloc.evaluation.html import markdown_to_html, page


def test_tables_headings_and_escaping():
    md = "# Title\n\n**bold** line\n\n| a | b <x> |\n|---|:---:|\n| 1 | 2 \\| 3 |\n"
    h = markdown_to_html(md)
    assert "<h1>Title</h1>" in h and "<b>bold</b>" in h
    assert "<th>b &lt;x&gt;</th>" in h and "<td>1</td>" in h and "---" not in h
    doc = page("r<e>port", h)
    assert doc.startswith("<!DOCTYPE html>") and "r&lt;e&gt;port" in doc
