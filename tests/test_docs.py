"""Every docstring example of the installed package runs and shows what it says.

Each module's examples run in a fresh temporary folder (the file examples write their own
generated recordings there), with ``np`` and ``astw`` imported, as a user pasting them would
have. The engine's own classes (``astw._astw``, whose docstrings live in the Rust bindings)
are searched too: the Python layer subclasses some of them, which hides their methods from a
search of the package alone.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil
from pathlib import Path

import numpy as np
import pytest

import astw
from astw import _astw

# Run as programs, not imported for their docstrings.
SCRIPTS = {"astw.__main__", "astw._aedat_child"}
MODULES = sorted(
    ["astw", *(name for _, name, _ in pkgutil.walk_packages(astw.__path__, "astw.") if name not in SCRIPTS)]
)
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def examples(name: str) -> list[doctest.DocTest]:
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder()
    if name == "astw._astw":
        # What a search of the package misses: classes it shows only subclassed, and the
        # extension's functions (their module is the extension).
        hidden = [
            value
            for key, value in vars(module).items()
            if inspect.isbuiltin(value) or (isinstance(value, type) and getattr(astw, key, None) is not value)
        ]
        found = [
            test
            for value in hidden
            for test in finder.find(value, f"astw._astw.{value.__name__}", module=False, globs={})
        ]
    else:
        found = finder.find(module, name)
    return [test for test in found if test.examples]


def run(tests: list[doctest.DocTest]) -> tuple[int, str]:
    report: list[str] = []
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    for test in tests:
        test.globs.update(np=np, astw=astw)
        runner.run(test, out=report.append)
    return runner.failures, "".join(report)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    failures, report = run(examples(name))
    assert failures == 0, report


def test_every_public_name_has_an_example() -> None:
    shown = {test.name.rsplit(".", 1)[-1] for name in MODULES for test in examples(name)}
    # Constants, the version and the ``Events`` type alias have nothing to run; an alias
    # (``stream`` for ``EventStream``) is shown by its target's examples.
    named = [name for name in astw.__all__ if not name.isupper() and name not in {"Events", "__version__"}]
    public = {getattr(astw, name).__name__.rsplit(".", 1)[-1] for name in named}
    assert public <= shown, sorted(public - shown)


def test_the_public_names_are_listed_before_they_load() -> None:
    """``dir(astw)`` (what completion shows) lists the names that load on first use too."""
    assert dir(astw) == sorted(astw.__all__) and {"preprocess", "evaluate", "synthetic"} <= set(dir(astw))
    assert all(getattr(astw, name) is not None for name in dir(astw))


def test_the_engine_classes_are_searched() -> None:
    names = {test.name for test in examples("astw._astw")}
    assert {"astw._astw.Partitioner.advance", "astw._astw.FrameStream.flush"} <= names, sorted(names)
    assert _astw.Partitioner.advance.__doc__
