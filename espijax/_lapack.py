"""LAPACK for XLA:CPU without importing `scipy.linalg`.

jaxlib ships no LAPACK: the first time a process lowers a CPU program that calls one (``eig``)
or calls an exported CPU program, jaxlib imports ``scipy.linalg.cython_blas`` and
``scipy.linalg.cython_lapack`` and copies the function pointers out of their ``__pyx_capi__``
capsules. Importing those two the usual way runs ``scipy/linalg/__init__.py`` first, whose
imports (scipy's array-API layer, which imports ``numpy.f2py`` and ``numpy.testing``) took
0.1 s of a warm ``evaluate``'s 1.7 s. `load_scipy_lapack` loads the two extension modules alone,
under their own names, so that jaxlib finds them in ``sys.modules``; the pointers, and so every
result, are the same. A later ``import scipy.linalg`` runs the package as usual, reuses the two
modules and binds them as its attributes (`_BindAfterImport`).

Anything unexpected (no such file, a failing load) leaves ``sys.modules`` as it was, and jaxlib
then imports `scipy.linalg` itself.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
import threading

_NAMES = ("cython_blas", "cython_lapack")
_LOCK = threading.Lock()
_done = False


class _BindAfterImport(importlib.abc.MetaPathFinder):
    """Finds ``scipy.linalg`` by the other finders and, once its module has run, sets the
    preloaded submodules as its attributes (an import binds a submodule only when it loads it)."""

    def find_spec(self, fullname, path, target=None):
        if fullname != "scipy.linalg":
            return None
        sys.meta_path.remove(self)
        spec = None
        for finder in sys.meta_path:
            spec = finder.find_spec(fullname, path, target) if hasattr(finder, "find_spec") else None
            if spec is not None:
                break
        if spec is None or spec.loader is None:
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            for name in _NAMES:
                if f"scipy.linalg.{name}" in sys.modules:
                    setattr(module, name, sys.modules[f"scipy.linalg.{name}"])

        spec.loader.exec_module = exec_module
        return spec


def load_scipy_lapack() -> None:
    """Put ``scipy.linalg.cython_blas`` and ``scipy.linalg.cython_lapack`` in ``sys.modules``
    without running ``scipy.linalg``'s package (module docstring). Idempotent and thread-safe."""
    global _done
    with _LOCK:
        if _done:
            return
        _done = True
        if "scipy.linalg" in sys.modules:
            return
        scipy = importlib.util.find_spec("scipy")
        if scipy is None or not scipy.submodule_search_locations:
            return
        folders = [os.path.join(root, "linalg") for root in scipy.submodule_search_locations]
        specs = [importlib.machinery.PathFinder.find_spec(f"scipy.linalg.{name}", folders) for name in _NAMES]
        if any(s is None or not isinstance(s.loader, importlib.machinery.ExtensionFileLoader) for s in specs):
            return  # found before anything is loaded: a partial preload would load a module twice
        added = []
        try:
            for spec in specs:
                if spec.name in sys.modules:
                    continue
                module = importlib.util.module_from_spec(spec)
                sys.modules[spec.name] = module
                added.append(spec.name)
                spec.loader.exec_module(module)
        except Exception:  # noqa: BLE001 - a speed-up only: jaxlib then imports scipy.linalg itself
            for name in added:
                sys.modules.pop(name, None)
            return
        if added:
            sys.meta_path.insert(0, _BindAfterImport())
