"""MkDocs hook: a link from a docs page to a file of the repository outside docs/ (a
benchmark's notes, a source file) works on GitHub but has no page on the site; on the site
it becomes the file's path in code, so that strict mode finds no broken link."""

from __future__ import annotations

import posixpath
import re

LINK = re.compile(r"(?<!!)\[([^\]]+)\]\(([^)\s]+)\)")


def on_page_markdown(markdown, page, config, files, **kwargs):
    base = posixpath.dirname(page.file.src_uri)

    def outside(match):
        text, target = match.groups()
        if re.match(r"^[a-z]+:|^#", target):
            return match.group(0)
        path = posixpath.normpath(posixpath.join(base, target.split("#", 1)[0]))
        if not path.startswith("../"):
            return match.group(0)
        repository_path = path[3:]
        return f"{text} (`{repository_path}` in the repository)"

    return LINK.sub(outside, markdown)
