"""Every public module, class, function and method of aerolearn has a docstring."""

import importlib
import inspect
import pkgutil

import aerolearn


def _public_objects():
    for info in pkgutil.walk_packages(aerolearn.__path__, "aerolearn."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        mod = importlib.import_module(info.name)
        yield info.name, mod
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if inspect.isclass(obj) or inspect.isfunction(obj):
                yield f"{info.name}.{name}", obj
                if inspect.isclass(obj):
                    for mname, meth in vars(obj).items():
                        if mname.startswith("_") or not inspect.isfunction(meth):
                            continue
                        yield f"{info.name}.{name}.{mname}", meth


def test_public_api_is_documented():
    missing = []
    for qual, obj in _public_objects():
        doc = inspect.getdoc(obj)
        if inspect.isfunction(obj) and "." in obj.__qualname__:
            # an override documented by its base class is fine
            cls_name = obj.__qualname__.rsplit(".", 1)[0]
            mod = inspect.getmodule(obj)
            cls = getattr(mod, cls_name, None)
            if cls is not None and any(
                getattr(base, obj.__name__, None) is not None
                and inspect.getdoc(getattr(base, obj.__name__))
                for base in cls.__mro__[1:]
            ):
                continue
        if not doc:
            missing.append(qual)
    assert not missing, "undocumented public objects:\n" + "\n".join(missing)
