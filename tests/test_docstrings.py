"""Every public name (`sensorless.__all__`) and every object the API reference page shows
has a numpydoc docstring that the site's parser (griffe, as mkdocstrings uses it) reads
without a warning: a summary line, a Parameters section naming exactly the parameters of
the signature, and a Returns section where the function returns a value."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import logging
import re
import textwrap
from pathlib import Path

import pytest

griffe = pytest.importorskip("griffe", reason="griffe comes with mkdocstrings-python (docs extra)")

import sensorless  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
API_PAGE = (ROOT / "docs" / "reference" / "api.md").read_text(encoding="utf-8")


def _shown():
    """(dotted path, member names) of each `::: path` block of the API page."""
    blocks = re.findall(r"^::: (\S+)\n((?:    .*\n)*)", API_PAGE, flags=re.M)
    for path, options in blocks:
        members = re.search(r"members: \[(.*?)\]", options)
        yield path, [m.strip() for m in members.group(1).split(",")] if members else []


SHOWN = list(_shown())


def _resolve(path):
    module, _, name = path.rpartition(".")
    try:
        return importlib.import_module(path)
    except ImportError:
        return getattr(importlib.import_module(module), name)


def _objects():
    for path, members in SHOWN:
        owner = _resolve(path)
        yield path, owner, None
        for member in members:
            yield f"{path}.{member}", owner, member


def _function(obj):
    return obj.fget if isinstance(obj, property) else getattr(obj, "__func__", obj)


def _parameters(func, skip_first):
    names = [p.name for p in inspect.signature(func).parameters.values()
             if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    return names[1:] if skip_first else names


def _returns_a_value(func) -> bool:
    tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    body = tree.body[0]

    def own(node):  # return statements of this function, not of nested ones
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
                continue
            if isinstance(child, ast.Return) and child.value is not None and not (
                    isinstance(child.value, ast.Constant) and child.value.value is None):
                yield child
            yield from own(child)

    return any(True for _ in own(body))


def _parse(text):
    """griffe's numpy sections of `text` and the warnings it logged while parsing."""
    records = []
    handler = logging.Handler()
    handler.emit = records.append
    logger = logging.getLogger("griffe")
    logger.addHandler(handler)
    try:
        sections = griffe.Docstring(text).parse("numpy")
    finally:
        logger.removeHandler(handler)
    return sections, [r.getMessage() for r in records if r.levelno >= logging.WARNING]


def _named(sections, kind):
    # numpydoc allows one entry for several names of one type: "x, y : float"
    return [name.strip() for s in sections if s.kind.value == kind for item in s.value
            for name in item.name.split(",")]


def _in_scenario_reference(cls) -> bool:
    from sensorless import docgen

    text = docgen.markdown()
    fields = [f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")]
    # a setting is a row of a table, a section a heading (`## [surface] with kind = ...`)
    missing = [f for f in fields if not re.search(rf"^\| `([\w.]+\.)?{f}` \||^## `\[{f}\]`",
                                                  text, flags=re.M)]
    return missing == []  # else its constructor's parameters need a Parameters section


CASES = list(_objects())


def test_the_api_page_shows_every_public_name():
    shown = {id(_resolve(path)) for path, _ in SHOWN}
    missing = [name for name in sensorless.__all__ if id(getattr(sensorless, name)) not in shown]
    assert missing == [], f"add to docs/reference/api.md: {missing}"


@pytest.mark.parametrize("path, owner, member", CASES, ids=[c[0] for c in CASES])
def test_docstring_is_numpydoc_with_parameters_and_returns(path, owner, member):
    obj = owner if member is None else inspect.getattr_static(owner, member)
    if member is not None and not hasattr(obj, "__doc__"):
        obj = getattr(owner, member)
    func = _function(obj)
    text = inspect.getdoc(func)
    assert text, f"{path} has no docstring"
    summary = text.split("\n\n", 1)[0]
    assert summary.strip() and summary[0].isupper() and summary.rstrip().endswith("."), \
        f"{path}: the summary is one sentence, capitalised, ending in a full stop"
    sections, warnings = _parse(text)
    assert warnings == [], f"{path}: {warnings}"
    if inspect.ismodule(func):
        return
    if inspect.isclass(func) and dataclasses.is_dataclass(func) and _in_scenario_reference(func):
        # a scenario section's fields are documented, with unit and range, by the
        # generated scenario reference (docgen reads the class docstring as its intro)
        return
    if inspect.isclass(func):
        signature_of = func.__init__ if "__init__" in vars(func) else func
        documented = _named(sections, "parameters") + _named(sections, "attributes")
        if issubclass(func, BaseException) or signature_of is object.__init__:
            params = []
        else:
            params = _parameters(func, skip_first=False)
        assert set(params) <= set(documented), \
            f"{path}: undocumented constructor parameters {sorted(set(params) - set(documented))}"
        return
    bound = member is not None and inspect.isclass(owner) and not isinstance(obj, staticmethod)
    params = _parameters(func, skip_first=bound)
    if isinstance(obj, property):
        return  # a property's docstring describes the value; it takes no parameters
    documented = _named(sections, "parameters") + _named(sections, "other parameters")
    assert documented == params, f"{path}: Parameters {documented}, signature {params}"
    if _returns_a_value(func):
        assert any(s.kind.value in ("returns", "yields") for s in sections), \
            f"{path} returns a value: add a Returns section"
