"""Reading an HTML page as a test does: its figures, tables, node strips, images and links."""

from __future__ import annotations

import base64
from html.parser import HTMLParser

PNG = b"\x89PNG\r\n\x1a\n"


class Page(HTMLParser):
    """What a reader sees: figures, tables, node strips, images and whether a script is needed."""

    def __init__(self) -> None:
        super().__init__()
        self.figures: list[str] = []
        self.tables: list[str] = []
        self.nodes: list[int] = []
        self.images: list[str] = []
        self.links: list[str] = []
        self.scripts = 0
        self.viewport = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if "data-figure" in a:
            self.figures.append(str(a["data-figure"]))
        if tag == "table":
            self.tables.append(str(a.get("data-table")))
        if "data-node" in a:
            self.nodes.append(int(str(a["data-node"])))
        if tag == "img":
            self.images.append(str(a.get("src")))
        if tag == "a" and a.get("href"):
            self.links.append(str(a["href"]))
        if tag == "script":
            self.scripts += 1
        if tag == "meta" and a.get("name") == "viewport":
            self.viewport = True


def assert_self_contained(page: Page) -> None:
    """Every image embedded as a PNG that decodes (none broken), no script, a viewport for phones."""
    assert page.images and page.scripts == 0 and page.viewport
    for src in page.images:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1]).startswith(PNG)
