"""The report's two pages: ``summary.md`` and a self-contained ``index.html`` (images embedded),
written from one ``Page`` so they cannot say different things."""

from __future__ import annotations

import base64
import dataclasses
import html
import json
from pathlib import Path
from typing import Any

import pandas as pd

from morphgen.analysis import stats as st
from morphgen.store import write_atomic


@dataclasses.dataclass
class Page:
    """What a report says, in reading order."""

    name: str
    status: str
    problems: list[str]
    """What the report could not use, one line each."""
    answers: list[str]
    sections: list[tuple[str, pd.DataFrame]]
    images: list[tuple[str, Path]]
    """(caption, PNG file)."""
    settings: dict[str, Any]
    versions: dict[str, str]


SCORES_ARE = "Scores are minus episode returns: lower is better."


def write(page: Page, out: Path) -> Path:
    """Write ``summary.md`` and ``index.html`` into ``out``; returns index.html's path."""
    write_atomic(out / "summary.md", markdown(page).encode())
    write_atomic(out / "index.html", html_page(page).encode())
    return out / "index.html"


def _versions_line(page: Page) -> str:
    return "Package versions: " + ", ".join(f"{k} {v}" for k, v in page.versions.items())


def markdown(page: Page) -> str:
    esc = st.markdown_text
    lines = [f"# {esc(page.name)}: report", "", f"{esc(page.status)}. {SCORES_ARE}", ""]
    if page.problems:
        lines += ["What this report could not use:", "", *[f"- {esc(p)}" for p in page.problems], ""]
    lines += [f"- {esc(a)}" for a in page.answers] + [""]
    for title, frame in page.sections:
        lines += [f"## {esc(title)}", "", st.markdown(frame), ""]
    lines += ["## Figures", ""] + [f"![{esc(title)}]({path.name})" for title, path in page.images] + [""]
    lines += ["## Settings", "", "```json", json.dumps(page.settings, indent=2), "```", "", _versions_line(page), ""]
    return "\n".join(lines)


_STYLE = (
    "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
    "table{border-collapse:collapse;font-size:12px;margin-bottom:1.5em}td,th{border:1px solid #ccc;"
    "padding:2px 6px;text-align:right}th{background:#eee}img{max-width:100%;margin:0.5em 0}</style>"
)


def html_page(page: Page) -> str:
    esc = html.escape
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>{esc(page.name)}: morphgen report</title>",
        _STYLE,
        "</head><body>",
        f"<h1>{esc(page.name)}</h1>",
        f"<p>{esc(page.status)}. {SCORES_ARE}</p>",
    ]
    if page.problems:
        parts += ["<p>What this report could not use:</p><ul class='problems'>"]
        parts += [f"<li>{esc(p)}</li>" for p in page.problems] + ["</ul>"]
    parts.append("<ul>" + "".join(f"<li>{esc(a)}</li>" for a in page.answers) + "</ul>")
    for title, frame in page.sections:
        parts.append(f"<h2>{esc(title)}</h2>")
        parts.append(st.text_frame(frame).to_html(index=False, border=0))
    parts.append("<h2>Figures</h2>")
    for title, path in page.images:
        data = base64.b64encode(path.read_bytes()).decode()
        parts.append(
            f"<figure><img alt='{esc(title)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{esc(title)}</figcaption></figure>"
        )
    parts.append("<h2>Settings</h2><pre>" + esc(json.dumps(page.settings, indent=2)) + "</pre>")
    parts.append(f"<p>{esc(_versions_line(page))}</p>")
    parts.append("</body></html>")
    return "\n".join(parts)
