"""reloc/evaluation/html.py: the static report page."""

from reloc.evaluation.html import markdown_to_html, page


def test_tables_headings_and_escaping():
    md = "# Title\n\n**bold** line\n\n| a | b <x> |\n|---|:---:|\n| 1 | 2 \\| 3 |\n"
    h = markdown_to_html(md)
    assert "<h1>Title</h1>" in h and "<b>bold</b>" in h
    assert "<th>b &lt;x&gt;</th>" in h and "<td>1</td>" in h and "---" not in h
    doc = page("r<e>port", h)
    assert doc.startswith("<!DOCTYPE html>") and "r&lt;e&gt;port" in doc


def test_figures_are_embedded_with_escaped_captions_and_missing_files_left_out(tmp_path):
    from reloc.evaluation.html import report_html

    png = tmp_path / "a_trajectory.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n")
    pictures = {"m <1> – s": [(png, "a_trajectory: 2 of 5 <off>"), tmp_path / "missing.png", png]}
    doc = report_html({"m": {}}, [], tmp_path, pictures)
    assert "<h2>m &lt;1&gt; – s</h2>" in doc and doc.count("data:image/png;base64,") == 2
    assert "<figcaption>a_trajectory: 2 of 5 &lt;off&gt;</figcaption>" in doc
    assert "<figcaption>a_trajectory</figcaption>" in doc and "missing" not in doc
