"""The report's Markdown subset renders to HTML with images inline."""

import base64

from vitacman.demo.report import last_value, markdown_to_html


def test_markdown_to_html_tables_images_code(tmp_path):
    png = b"\x89PNG\r\n\x1a\nnot really"
    (tmp_path / "plot.png").write_bytes(png)
    page = markdown_to_html("# Title\n\n| a | b |\n|---|---:|\n| `x<y` | 2 |\n\n"
                            "![a plot](plot.png)\n\n```yaml\nk: <v>\n```\ntext & more\n",
                            tmp_path)
    assert "<h1>Title</h1>" in page
    assert ('<tr><th>a</th><th style="text-align:right">b</th></tr>'  # `---:` aligns right
            '<tr><td><code>x&lt;y</code></td><td style="text-align:right">2</td></tr>') in page
    assert base64.b64encode(png).decode() in page and "data:image/png" in page
    assert "<pre>k: &lt;v&gt;</pre>" in page and "<p>text &amp; more</p>" in page
    assert "---" not in page  # the alignment row is not a table row


def test_bold_cells_render_as_strong_not_as_asterisks(tmp_path):
    page = markdown_to_html("| a | b |\n|---|---|\n| **0.27 ± 0.29** | `**x**` |\n\n"
                            "odd ** marker\n", tmp_path)
    assert "<td><strong>0.27 ± 0.29</strong></td>" in page
    assert "<code>**x**</code>" in page and "<p>odd ** marker</p>" in page


def test_last_value_skips_rows_without_the_key():
    rows = [{"epoch": 0, "val/loss": 2.0}, {"epoch": 0, "train/loss": 1.0},
            {"epoch": 1, "val/loss": 1.5}, {"epoch": 1}]
    assert last_value(rows, "val/loss") == 1.5
    assert last_value(rows, "val/angle_deg") is None
