"""Public names of a package that live in its submodules, imported on first use (PEP 562).

A package uses this only where importing its submodules eagerly is measured to slow a light path (its
``__init__`` says which and by how much); every other package imports its API at the top.
"""

from __future__ import annotations

import importlib
import sys
from typing import Callable


def lazy_exports(package: str, modules: dict[str, tuple[str, ...]]
                 ) -> tuple[Callable[[str], object], Callable[[], list[str]], list[str]]:
    """``(__getattr__, __dir__, __all__)`` for `package`, whose public names are those of `modules`
    (submodule name relative to the package -> the names it gives). A name is imported on first access
    and then kept in the package, so later accesses are plain attribute reads."""
    where = {name: module for module, names in modules.items() for name in names}
    if len(where) != sum(len(names) for names in modules.values()):
        raise ValueError(f"{package}: a public name is given by two submodules")

    def __getattr__(name: str) -> object:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__, sorted(where)


__all__ = ["lazy_exports"]
