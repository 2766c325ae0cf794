"""A griffe extension for the API reference: Sphinx roles in the docstrings shown as code.

The docstrings are numpydoc, written for Sphinx too, so they cross-reference with roles such as
:func:`simulate` or :class:`puio.Column`. mkdocstrings renders Markdown, where a role would show as
``:func:`` before the name; this turns ``:role:`target``` into ```target``` (``~a.b`` into ``b``).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|attr|data|mod|obj|exc|const):`~?([^`]+)`")


def _plain(match: re.Match[str]) -> str:
    target = match.group(1)
    return f"`{target.rsplit('.', 1)[-1] if match.group(0).count('~') else target}`"


class SphinxRoles(griffe.Extension):
    """Rewrites the roles of every docstring as it is loaded."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = _ROLE.sub(_plain, obj.docstring.value)
