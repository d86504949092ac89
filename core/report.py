"""Self-contained HTML reports (tables and matplotlib figures embedded; readable offline).

One small builder shared by the recovery, adjustment, regeneration and demo reports::

    rep = HtmlReport("EGSM recovery")
    rep.heading("Table III", level=2)
    rep.table(["image", "RMSE line (px)"], [["A", 0.001]], caption="...")
    rep.figure(fig, caption="...")          # a matplotlib Figure (Agg backend), embedded as PNG
    rep.write("report.html")                # atomic

Numbers in tables are formatted with :func:`fmt` (significant digits, NaN as an en dash). No
external resources (no CSS/JS links, no remote images): the file opens anywhere.
"""

from __future__ import annotations

import base64
import datetime
import html
import io
import math
import os
from collections.abc import Iterable, Sequence
from typing import Any

from .fileio import atomic_write_text

_CSS = """
body{font-family:sans-serif;margin:2em;max-width:70em;color:#222}
h1{border-bottom:2px solid #357;padding-bottom:.2em}
table{border-collapse:collapse;margin:.5em 0 1.2em 0;font-size:.92em}
th,td{border:1px solid #bbb;padding:.25em .6em;text-align:right}
th{background:#e8eef4} td:first-child,th:first-child{text-align:left}
caption{caption-side:top;text-align:left;font-weight:bold;padding:.3em 0}
figure{margin:1em 0} figcaption{font-size:.9em;color:#444}
img{max-width:100%} .note{color:#555;font-size:.9em} code{background:#f3f3f3}
"""


def fmt(value: Any, digits: int = 4) -> str:
    """A table cell: floats to ``digits`` significant digits, NaN/None as an en dash."""
    if value is None:
        return "\u2013"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return "\u2013"
        if value == 0.0:
            return "0"
        if 1e-4 <= abs(value) < 1e6:
            return f"{value:.{digits}g}"
        return f"{value:.{max(digits - 1, 1)}e}"
    try:  # numpy scalars
        import numpy as np

        if isinstance(value, np.integer):
            return str(int(value))
        if isinstance(value, np.floating):
            return fmt(float(value), digits)
    except ImportError:  # pragma: no cover
        pass
    return str(value)


class HtmlReport:
    """Accumulates sections and writes one self-contained HTML file."""

    def __init__(self, title: str, subtitle: str | None = None) -> None:
        self.title = title
        self._parts: list[str] = [f"<h1>{html.escape(title)}</h1>"]
        stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
        sub = f"{html.escape(subtitle)} \u2014 " if subtitle else ""
        self._parts.append(f'<p class="note">{sub}generated {stamp} by egsm</p>')

    def heading(self, text: str, level: int = 2) -> HtmlReport:
        level = min(max(int(level), 2), 6)
        self._parts.append(f"<h{level}>{html.escape(text)}</h{level}>")
        return self

    def paragraph(self, text: str, *, note: bool = False) -> HtmlReport:
        cls = ' class="note"' if note else ""
        self._parts.append(f"<p{cls}>{html.escape(text)}</p>")
        return self

    def table(
        self,
        header: Sequence[str],
        rows: Iterable[Sequence[Any]],
        caption: str | None = None,
        digits: int = 4,
    ) -> HtmlReport:
        out = ["<table>"]
        if caption:
            out.append(f"<caption>{html.escape(caption)}</caption>")
        out.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr>")
        for row in rows:
            out.append("<tr>" + "".join(
                f"<td>{html.escape(fmt(v, digits))}</td>" for v in row) + "</tr>")
        out.append("</table>")
        self._parts.append("\n".join(out))
        return self

    def figure(self, fig: Any, caption: str | None = None, dpi: int = 110) -> HtmlReport:
        """Embed a matplotlib Figure as a base64 PNG (the figure is closed afterwards)."""
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
        try:
            import matplotlib.pyplot as plt

            plt.close(fig)
        except Exception:  # noqa: BLE001 - a Figure not made by pyplot needs no closing
            pass
        data = base64.b64encode(buf.getvalue()).decode("ascii")
        cap = f"<figcaption>{html.escape(caption)}</figcaption>" if caption else ""
        self._parts.append(
            f'<figure><img alt="{html.escape(caption or "figure")}" '
            f'src="data:image/png;base64,{data}">{cap}</figure>')
        return self

    def raw(self, fragment: str) -> HtmlReport:
        """Append a trusted HTML fragment (e.g. another report's body)."""
        self._parts.append(fragment)
        return self

    def body(self) -> str:
        return "\n".join(self._parts)

    def html(self) -> str:
        return (
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(self.title)}</title><style>{_CSS}</style></head>"
            f"<body>\n{self.body()}\n</body></html>\n"
        )

    def write(self, path: str | os.PathLike[str]) -> str:
        """Write the report atomically; returns the path."""
        atomic_write_text(os.fspath(path), self.html())
        return os.fspath(path)


def new_figure(*args: Any, **kwargs: Any) -> Any:
    """A matplotlib Figure on the Agg backend (never touches a GUI backend; thread-safe use)."""
    from matplotlib.figure import Figure

    return Figure(*args, **kwargs)
