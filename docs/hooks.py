"""mkdocs hooks of the documentation build (mkdocs.yml ``hooks:``).

The docstrings use Sphinx cross-reference roles (``:func:`simulate```), which Markdown
renders as the role's name followed by the code: the role's name is dropped from the page.
"""

from __future__ import annotations

import html as html_lib
import re

_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|attr|data|mod|exc|obj|const):(?=<code>)")


def on_page_content(html: str, **kwargs) -> str:
    """The page's HTML without the Sphinx role prefixes before inline code."""
    return _ROLE.sub("", html)


# -- math: TeX to MathML when the site is built --------------------------------------------
# pymdownx.arithmatex (generic) leaves $...$ as <span class="arithmatex">\(...\)</span> and
# $$...$$ as <div class="arithmatex">\[...\]</div>; browsers render MathML themselves, so
# the pages need no script and nothing from off the machine.
_MATH = re.compile(r'<(span|div) class="arithmatex">\\([(\[])(.*?)\\[)\]]</\1>', re.S)


def _mathml(match: re.Match) -> str:
    from latex2mathml.converter import convert

    # the converter lays out align* as a table; aligned it would run into one line
    tex = html_lib.unescape(match.group(3)).strip().replace("{aligned}", "{align*}")
    display = "block" if match.group(2) == "[" else "inline"
    return convert(tex, display=display)


def on_post_page(output: str, **kwargs) -> str:
    """Every page's math as MathML."""
    return _MATH.sub(_mathml, output)
