"""Package attributes imported on first use (PEP 562), so that importing a package, or one of its
submodules, does not import all of its siblings: CLI start-up pays only for what a command uses.

In a package ``__init__``::

    __getattr__, __dir__ = lazy_attributes(__name__, {"dataset": ("Dataset", "read_dataset"), ...})

``pkg.Dataset`` then imports ``pkg.dataset`` on first access and caches the value in the package's
namespace (later accesses are plain attribute reads); ``pkg.dataset`` (a submodule by name) is imported
on first access too, as ``import pkg`` used to make it available.  ``from pkg import Dataset`` works
the same way.  Unknown names raise AttributeError as usual.
"""

from __future__ import annotations

import sys
from importlib.util import find_spec
from typing import Callable, Mapping, Sequence

__all__ = ["lazy_attributes"]


def lazy_attributes(package: str, table: Mapping[str, Sequence[str]]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for the package ``package`` (its ``__name__``).

    ``table`` maps a submodule name relative to the package (``"dataset"``, or ``"mfid.errors"`` absolute when
    it contains a dot) to the public names it provides.  Raises AttributeError from ``__getattr__`` for a name
    that is neither in ``table`` nor a submodule of the package.
    """
    owner = {name: module if "." in module else f"{package}.{module}"
             for module, names in table.items() for name in names}

    def import_module(name: str):  # the import statement's machinery, which ``python -X importtime`` reports
        __import__(name)
        return sys.modules[name]

    def __getattr__(name: str):
        module = owner.get(name)
        if module is not None:
            value = getattr(import_module(module), name)
        elif not name.startswith("__") and find_spec(f"{package}.{name}") is not None:
            value = import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(owner))

    return __getattr__, __dir__
