"""Packaging facts a fresh clone depends on: what `pip install .` brings, and that the package
docstrings name modules that exist."""
from __future__ import annotations

import importlib
import re

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

import rsk.kb

from .conftest import ROOT


def test_the_oxigraph_server_that_rsk_serve_runs_is_a_main_dependency():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    names = {re.split(r"[<>=!~; \[]", d, maxsplit=1)[0].lower() for d in project["dependencies"]}
    assert "oxigraph" in names and "pyoxigraph" in names


def test_every_package_is_installed():
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    for folder in (ROOT / "kb").rglob("__init__.py"):
        name = "rsk.kb" + "".join("." + p for p in folder.parent.relative_to(ROOT / "kb").parts)
        assert name in tool["packages"], f"{name} is missing from pyproject.toml's packages"


def test_the_kb_docstring_names_modules_that_exist(monkeypatch):
    named = set(re.findall(r"`(rsk\.kb\.[a-z_.]+)`", rsk.kb.__doc__))
    assert "rsk.kb.rdf" in named and "rsk.kb.graph" in named
    for name in named:
        importlib.import_module(name)
    usage = rsk.kb.__doc__.split("\n\n")[1].strip()
    assert usage.startswith("from rsk.kb")
    monkeypatch.chdir(ROOT)
    exec(usage, {})  # the usage line runs as written
