"""HtmlReport: self-contained output (embedded PNG that decodes, escaped text, number format)."""

from __future__ import annotations

import base64
import re

from egsm.core.report import HtmlReport, fmt, new_figure


def test_report_is_self_contained(tmp_path):
    rep = HtmlReport("T <1>", subtitle="demo")
    rep.heading("Table III").table(["image", "rmse"], [["a&b", 0.00123456], ["c", float("nan")]],
                                   caption="cap")
    fig = new_figure(figsize=(3, 2))
    fig.add_subplot(111).plot([0, 1], [1, 0])
    rep.figure(fig, caption="a line")
    path = rep.write(tmp_path / "r.html")
    text = open(path, encoding="utf-8").read()
    assert "T &lt;1&gt;" in text and "a&amp;b" in text and "0.001235" in text and "\u2013" in text
    assert not re.search(r'(src|href)="(http|//|file:)', text)
    png = base64.b64decode(re.search(r"base64,([A-Za-z0-9+/=]+)", text).group(1))
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000
    assert not list(tmp_path.glob("*.tmp*"))


def test_fmt():
    assert fmt(1.23456789e-7) == "1.235e-07"
    assert fmt(3) == "3" and fmt(True) == "yes" and fmt(None) == "\u2013"
