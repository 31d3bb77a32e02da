"""mkdocs hooks of the documentation build (mkdocs.yml ``hooks:``).

The docstrings use Sphinx cross-reference roles (``:func:`simulate```), which Markdown
renders as the role's name followed by the code: the role's name is dropped from the page.
"""

from __future__ import annotations

import re

_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|attr|data|mod|exc|obj|const):(?=<code>)")


def on_page_content(html: str, **kwargs) -> str:
    """The page's HTML without the Sphinx role prefixes before inline code."""
    return _ROLE.sub("", html)
