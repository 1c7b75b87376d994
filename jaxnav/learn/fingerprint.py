"""What a function computes, as a fingerprint a sweep can record and compare (:func:`fingerprint`).

A function's name does not say what it computes: two lambdas in one function, two closures of
one factory, two ``functools.partial``\\s of one function, a function redefined under the same
name and two instances of one callable class share a qualified name. The fingerprint is built
from what determines the outputs instead:

- the code: the bytecode, constants and names of the function's code object (nested functions
  and lambdas included), and of the functions and classes of its own module (or script) that it
  reaches through its globals, the helpers beside it; line numbers and file names are left out,
  so moving a function within its file keeps its fingerprint;
- the values: what it closes over, its defaults, the module-level values it reads (numbers,
  strings, arrays, containers, dataclass and equinox-module instances, by value; arrays by a
  hash of their bytes), the arguments and keywords of a ``functools.partial``, the instance of
  a bound method, the fields of a callable instance.

Functions and classes of other modules (jax, numpy, jaxnav, the user's other modules) count by
their qualified name: a change there is not seen, nor is what fn reads from files or the
environment. A value that cannot be described (an open file, a lock, an
object without fields) makes :func:`fingerprint` raise :class:`Unfingerprintable`, naming where
it sits; a caller that knows better passes ``version=`` to :func:`jaxnav.learn.sweep.sweep`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import sys
import types
from typing import Any, Callable

import numpy as np

_PLAIN = (type(None), bool, int, float, complex, str, bytes)
_MAX_DEPTH = 12


class Unfingerprintable(ValueError):
    """fn holds a value whose effect on the outputs cannot be described."""


class _Describer:
    """A nested list describing a value; with ``values=False`` the data (numbers, strings,
    arrays outside code) are left out, so two descriptions differ only if the code does."""

    def __init__(self, home: str, values: bool = True):
        self.home = home  # fn's module (or script): the functions and classes defined there are followed
        self.values = values
        self.seen: dict[int, str] = {}

    def code(self, co: types.CodeType) -> list:
        consts = [self.code(c) if isinstance(c, types.CodeType) else repr(c) for c in co.co_consts]
        return ["code", co.co_code.hex(), consts, list(co.co_names), list(co.co_varnames), co.co_argcount,
                co.co_kwonlyargcount, co.co_flags]

    def function(self, f: types.FunctionType, where: str, depth: int) -> list:
        if id(f) in self.seen:  # recursion (a function that reads itself through its globals)
            return ["seen", self.seen[id(f)]]
        self.seen[id(f)] = f.__qualname__
        cells = [self.value(c.cell_contents if _filled(c) else None, f"{where}: the closure variable {n!r}", depth + 1)
                 for n, c in zip(f.__code__.co_freevars, f.__closure__ or ())]
        reads = {}
        for name in _global_names(f.__code__):
            if name in f.__globals__:
                reads[name] = self.value(f.__globals__[name], f"{where}: the global {name!r}", depth + 1)
        return ["function", f.__qualname__, self.code(f.__code__), cells,
                self.value(f.__defaults__, f"{where}: its defaults", depth + 1),
                self.value(f.__kwdefaults__, f"{where}: its keyword defaults", depth + 1), reads]

    def value(self, v: Any, where: str, depth: int) -> Any:
        if depth > _MAX_DEPTH:
            raise Unfingerprintable(f"{where} nests too deeply to fingerprint")
        if isinstance(v, _PLAIN):
            return [type(v).__name__, repr(v) if self.values else ""]
        if isinstance(v, (list, tuple)):
            return [type(v).__name__] + [self.value(x, f"{where}[{i}]", depth + 1) for i, x in enumerate(v)]
        if isinstance(v, (set, frozenset)):
            return [type(v).__name__] + sorted(repr(self.value(x, where, depth + 1)) for x in v)
        if isinstance(v, dict):
            return ["dict"] + [[repr(k), self.value(x, f"{where}[{k!r}]", depth + 1)] for k, x in v.items()]
        if isinstance(v, np.dtype):
            return ["dtype", str(v)]
        if hasattr(v, "__array__") and hasattr(v, "dtype") and hasattr(v, "shape"):
            try:
                a = np.asarray(v)
            except Exception as e:  # a traced value has no bytes
                raise Unfingerprintable(f"{where} is an array without concrete values ({type(v).__name__})") from e
            data = hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest() if self.values else ""
            return ["array", str(a.dtype), list(a.shape), data]
        if isinstance(v, types.ModuleType):
            return ["module", v.__name__]
        if isinstance(v, functools.partial):
            return ["partial", self.value(v.func, f"{where}.func", depth + 1),
                    self.value(v.args, f"{where}.args", depth + 1), self.value(v.keywords, f"{where}.keywords", depth + 1)]
        if isinstance(v, types.MethodType):
            return ["method", self.value(v.__func__, where, depth + 1),
                    self.value(v.__self__, f"{where}'s instance", depth + 1)]
        if isinstance(v, types.FunctionType):
            if v.__module__ == self.home:
                return self.function(v, f"{where} ({v.__qualname__})", depth)
            return ["function", f"{v.__module__}.{v.__qualname__}"]
        if isinstance(v, type) and v.__module__ == self.home:  # a class beside fn: its methods count
            return self.cls(v, where, depth)
        if isinstance(v, (types.BuiltinFunctionType, type)) or callable(v) and hasattr(v, "__qualname__") \
                and getattr(v, "__module__", None) != self.home and not dataclasses.is_dataclass(v):
            return ["named", f"{getattr(v, '__module__', '?')}.{getattr(v, '__qualname__', type(v).__qualname__)}"]
        if dataclasses.is_dataclass(v):  # frozen configs, equinox modules: their class and fields
            return ["instance", self.cls(type(v), where, depth),
                    [[f.name, self.value(getattr(v, f.name, None), f"{where}.{f.name}", depth + 1)]
                     for f in dataclasses.fields(v)]]
        if hasattr(v, "__dict__") and callable(v):  # a callable instance: its class and its attributes
            return ["instance", self.cls(type(v), where, depth),
                    [[k, self.value(x, f"{where}.{k}", depth + 1)] for k, x in sorted(vars(v).items())]]
        raise Unfingerprintable(f"{where} is a {type(v).__module__}.{type(v).__qualname__}, whose effect on the "
                                "outputs cannot be described")

    def cls(self, c: type, where: str, depth: int) -> list:
        if c.__module__ != self.home:
            return ["class", f"{c.__module__}.{c.__qualname__}"]
        methods = {k: self.function(m, f"{where}'s {c.__qualname__}.{k}", depth + 1)
                   for k, m in sorted(vars(c).items()) if isinstance(m, types.FunctionType)}
        return ["class", f"{c.__module__}.{c.__qualname__}", methods]


def _filled(cell) -> bool:
    try:
        cell.cell_contents
    except ValueError:  # an empty cell: a variable assigned after the closure was made
        return False
    return True


def _global_names(co: types.CodeType) -> list[str]:
    names = list(co.co_names)
    for c in co.co_consts:
        if isinstance(c, types.CodeType):
            names += _global_names(c)
    return sorted(set(names))


def fingerprint(fn: Callable) -> dict[str, str]:
    """{"function": fn's qualified name, "code": a hash of its code, "values": a hash of the
    code with the values it closes over or is bound to}: see the module doc. Raises
    :class:`Unfingerprintable` naming the value that cannot be described."""
    inner = fn
    while isinstance(inner, functools.partial):
        inner = inner.func
    inner = getattr(inner, "__func__", inner)
    module = getattr(inner, "__module__", None) or type(inner).__module__
    home = module
    if module == "__main__":  # a script run directly names its module as when imported
        module = getattr(sys.modules.get("__main__"), "__file__", "__main__").rsplit("/", 1)[-1].removesuffix(".py")
    name = f"{module}.{getattr(inner, '__qualname__', type(inner).__qualname__)}"
    digest = lambda desc: hashlib.sha256(repr(desc).encode()).hexdigest()[:16]  # noqa: E731
    return {"function": name, "code": digest(_Describer(home, values=False).value(fn, "fn", 0)),
            "values": digest(_Describer(home).value(fn, "fn", 0))}
