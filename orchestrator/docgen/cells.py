"""Text into the Markdown of the generated pages: table cells and inline code."""

from __future__ import annotations


def escape(text: str) -> str:
    """Plain text for a Markdown table cell: no HTML, no table or link syntax."""
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    for c in "\\|[]*`":
        text = text.replace(c, "\\" + c)
    return text.replace("\n", " ")


def code(text) -> str:
    """Inline code (a pipe inside it does not end a table cell)."""
    text = str(text)
    return f"`` {text} ``" if "`" in text else f"`{text}`"
