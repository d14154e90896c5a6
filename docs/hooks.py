"""mkdocs hook: render the Sphinx-flavoured bits of aerolearn's docstrings in the API pages.

aerolearn's numpy-style docstrings write ``name : meaning, unit`` in their Parameters and
Attributes sections (the signature carries the type) and cross-reference with Sphinx roles
(``:class:`~aerolearn.log.Log```). mkdocstrings shows the text after the colon as a type and
leaves the roles as they are; this hook, run on every page's HTML, shows that text as the entry's
description and a role as its code name (``~`` keeping the last part only, as Sphinx does).
"""

from __future__ import annotations

import html
import re

#: "(<code>TEXT</code>[, default: <code>D</code>]) – <div ...>" of the list section style
_ENTRY = re.compile(
    r"\(<code>(?P<text>[^<]*)</code>(?:,\s*default:\s*<code>(?P<default>[^<]*)</code>\s*)?\)"
    r'\s*–\s*(?P<open><div class="doc-md-description">)',
)
#: a Returns entry: "<code>TEXT</code> – <div ...>" (no name, no parentheses)
_RETURN = re.compile(
    r'(?P<item>field-body">\s*)<code>(?P<text>[^<]*)</code>\s*–\s*'
    r'(?P<open><div class="doc-md-description">)'
)
#: a Sphinx role around a code span, as Markdown rendered it
_ROLE = re.compile(r":(?:class|func|meth|mod|attr|data|exc|obj|const):<code>(~?)([^<]*)</code>")
#: a Sphinx role left in plain text (the type slot is not Markdown)
_ROLE_TEXT = re.compile(r":(?:class|func|meth|mod|attr|data|exc|obj|const):`(~?)([^`]*)`")
_LITERAL = re.compile(r"``([^`]+)``|`([^`]+)`")


def _name(tilde: str, target: str) -> str:
    return target.rsplit(".", 1)[-1] if tilde else target


def _text(text: str) -> str:
    """The type-slot text (already HTML-escaped) with its roles and literals as code."""
    raw = html.unescape(text)
    raw = _ROLE_TEXT.sub(lambda m: f"`{_name(m.group(1), m.group(2))}`", raw)
    parts, last = [], 0
    for m in _LITERAL.finditer(raw):
        parts.append(html.escape(raw[last : m.start()], quote=False))
        parts.append(f"<code>{html.escape(m.group(1) or m.group(2), quote=False)}</code>")
        last = m.end()
    parts.append(html.escape(raw[last:], quote=False))
    return "".join(parts)


def _entry(m: re.Match) -> str:
    default = f" (default: <code>{m['default']}</code>)" if m["default"] is not None else ""
    return f"– {_text(m['text'])}{default} {m['open']}"


def on_page_content(content: str, **kwargs) -> str:
    """Rewrite the rendered HTML of a page (mkdocs event)."""
    if "doc-section-item" not in content and ":<code>" not in content:
        return content
    content = _ENTRY.sub(_entry, content)
    content = _RETURN.sub(lambda m: f"{m['item']}{_text(m['text'])} {m['open']}", content)
    return _ROLE.sub(lambda m: f"<code>{_name(m.group(1), m.group(2))}</code>", content)
