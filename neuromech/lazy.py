"""Packages whose public names load on first use.

``ocp``, ``estimation`` and ``batch`` export many names from many modules; importing them all
whenever one command's module is loaded (``neuromech predict-force`` loads ``estimation.subject_cli``,
hence the package) costs a few hundred ms that the command never uses. A package lists its exports
as ``{name: submodule}`` and calls :func:`lazy_exports`: the submodule is imported the first time
one of its names is read, and ``from package import name`` and ``package.name`` work as before.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
import types


def lazy_exports(package: str, exports: dict[str, str]) -> None:
    """Make the names of ``exports`` (public name -> the submodule defining it, relative, e.g.
    ``"closed_loop"``) load on first use in the package ``package`` (its ``__name__``).

    A name that is also its submodule's name (``estimation.identify``, the function, defined in the
    module ``estimation.identify``) stays the function whenever the submodule gets imported: the
    import system binds a submodule on its package, and the package's class turns that binding
    into the exported name.
    """
    module = sys.modules[package]

    class LazyPackage(types.ModuleType):
        def __getattr__(self, name: str):
            if name not in exports:
                # a submodule not imported yet (``nm.parameters.SCHEMA``), as an eager package had it
                if not name.startswith("__") and importlib.util.find_spec(f"{package}.{name}") is not None:
                    return importlib.import_module(f"{package}.{name}")
                raise AttributeError(f"module {package!r} has no attribute {name!r}")
            value = getattr(importlib.import_module(f"{package}.{exports[name]}"), name)
            self.__dict__[name] = value     # the next read is a plain lookup
            return value

        def __setattr__(self, name: str, value) -> None:
            if (exports.get(name) == name and isinstance(value, types.ModuleType)
                    and value.__name__ == f"{package}.{name}"):
                value = getattr(value, name)
            super().__setattr__(name, value)

        def __dir__(self) -> list[str]:
            return sorted(set(self.__dict__) | set(exports))

    module.__class__ = LazyPackage
