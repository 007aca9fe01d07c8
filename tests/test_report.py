"""The HTML report's rendering of the prediction benchmark's markdown."""
from __future__ import annotations

from physaug.report import _markdown_html


def test_markdown_tables_lists_and_headings():
    md = ("# Motion-prediction benchmark\nMPJPE (mm) <28 joints>\n\n## Held out: tr\n\n"
          "| predictor | 500 ms |\n|---|---|\n| GRU | 182.8 ± 1.6 |\n| MLP | 174.0 |\n\n"
          "- GRU, noise vs real: +1.4%\n- aim: NOT MET\n\n![MPJPE](prediction.png)\n")
    h = _markdown_html(md)
    assert "<h3>Motion-prediction benchmark</h3>" in h and "<h4>Held out: tr</h4>" in h
    assert "<p>MPJPE (mm) &lt;28 joints&gt;</p>" in h  # escaped
    assert "<th>predictor</th><th>500 ms</th>" in h
    assert h.count("<tr>") == 3 and "<td>182.8 ± 1.6</td>" in h and "---" not in h
    assert "<ul><li>GRU, noise vs real: +1.4%</li><li>aim: NOT MET</li></ul>" in h
    assert "prediction.png" not in h and "|" not in h
