"""An HTML page as a browser's parser would see it: tags, text and tables (Python's own HTML parser)."""
from __future__ import annotations

from html.parser import HTMLParser


class Page(HTMLParser):
    """Tags with attributes, text, and the tables (caption, rows of cell texts) of one HTML page."""

    def __init__(self, html: str):
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []
        self.tables: list[dict] = []
        self._stack: list[dict] = []
        self._cell: list[str] | None = None
        self._in_caption = False
        self.feed(html)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append((tag, attrs))
        if tag == "table":
            self._stack.append({"caption": "", "rows": [], "titles": []})
        elif tag == "tr" and self._stack:
            self._stack[-1]["rows"].append([])
            self._stack[-1]["titles"].append([])
        elif tag in ("td", "th") and self._stack:
            self._cell = []
            self._stack[-1]["titles"][-1].append(attrs.get("title"))
        elif tag == "caption":
            self._in_caption = True

    def handle_endtag(self, tag):
        if tag == "table" and self._stack:
            self.tables.append(self._stack.pop())
        elif tag in ("td", "th") and self._stack and self._cell is not None:
            self._stack[-1]["rows"][-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == "caption":
            self._in_caption = False

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)
        if self._in_caption and self._stack:
            self._stack[-1]["caption"] += data

    @property
    def all_text(self) -> str:
        return " ".join(" ".join(self.text).split())

    def table(self, caption: str) -> dict:
        found = [t for t in self.tables if t["caption"].strip() == caption]
        assert len(found) == 1, f"expected one table captioned {caption!r}, found {[t['caption'] for t in self.tables]}"
        return found[0]
