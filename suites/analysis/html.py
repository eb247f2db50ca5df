"""Markdown -> a standalone HTML page, for the subset the report and leaderboard write.

Headings (#, ##, ###, ####), paragraphs, pipe tables, ``![alt](src)`` images, ``- `` lists,
**bold** and `code`. A dependency-free converter keeps the output byte-stable.
"""

from __future__ import annotations

import html
import re

STYLE = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}th,td{border:1px solid #ccc;padding:3px 8px}
th{background:#f3f3f3}img{max-width:100%}code{background:#f3f3f3;padding:0 3px}"""


def _inline(text: str) -> str:
    text = html.escape(text, quote=False)
    text = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", text)
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", text)


def _row(line: str, cell: str) -> str:
    # split on the pipes between cells, not on a cell's own escaped "\|" (suites.analysis.tables)
    inner = line.strip()[1:-1] if line.strip().endswith("|") else line.strip()[1:]
    cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", inner)]
    return "<tr>" + "".join(f"<{cell}>{_inline(c)}</{cell}>" for c in cells) + "</tr>"


def markdown_to_html(markdown: str, title: str = "report") -> str:
    out, para, lines = [], [], markdown.splitlines()

    def flush():
        if para:
            out.append("<p>" + _inline(" ".join(para)) + "</p>")
            para.clear()

    i = 0
    while i < len(lines):
        line = lines[i]
        image = re.fullmatch(r"!\[(.*)\]\((.+)\)", line.strip())
        heading = re.match(r"(#{1,4}) (.*)", line)
        if not line.strip():
            flush()
        elif heading:
            flush()
            level = len(heading.group(1))
            out.append(f"<h{level}>{_inline(heading.group(2))}</h{level}>")
        elif image:
            flush()
            out.append(f'<p><img src="{html.escape(image.group(2))}" alt="{html.escape(image.group(1))}"></p>')
        elif line.startswith("|"):
            flush()
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append(lines[i])
                i += 1
            body = [r for r in rows[1:] if not re.fullmatch(r"\|[-|: ]+\|?", r.strip())]
            out.append("<table>" + _row(rows[0], "th") + "".join(_row(r, "td") for r in body) + "</table>")
            continue
        elif line.startswith("- "):
            flush()
            items = []
            while i < len(lines) and lines[i].startswith("- "):
                items.append(f"<li>{_inline(lines[i][2:])}</li>")
                i += 1
            out.append("<ul>" + "".join(items) + "</ul>")
            continue
        else:
            para.append(line.strip())
        i += 1
    flush()
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
            f"<style>{STYLE}</style></head><body>\n" + "\n".join(out) + "\n</body></html>\n")
