"""Option schemas as Python sees them (docs/spec.md §9): each schema is declared once in Rust
(clap flags + serde keys: the calibration request, the extraction options) and read here as
a tuple of ``{name, flag, default, help}`` dicts; :func:`takes_options` gives a function its
keyword signature and docstring from one, :func:`request` turns keyword arguments into the
JSON object the native core reads."""

import inspect
import json


def _json_value(v):
    # numpy scalars and other numbers that json does not know.
    if hasattr(v, "item"):
        return v.item()
    raise TypeError(f"{v!r} ({type(v).__name__}) is not an option value")


def request(where, options, schema, what, exclude=(), normalise=None):
    """``options`` as the JSON object the core reads. A name that is not in ``schema`` (less
    ``exclude``) is a TypeError listing the ones ``where`` takes; the values are checked by
    the core, as the CLI checks its flags. ``normalise`` adjusts the dict first."""
    valid = [o["name"] for o in schema if o["name"] not in exclude]
    for key in options:
        if key not in valid:
            raise TypeError(
                f"{where}() got an unexpected keyword argument {key!r}; its {what} options "
                f"are {', '.join(valid)}"
            )
    o = dict(options)
    if normalise is not None:
        normalise(o)
    return json.dumps(o, default=_json_value)


def takes_options(schema, heading, exclude=()):
    """Gives a function taking ``**options`` the signature and docstring of the options of
    ``schema`` it takes, so ``help()``, ``inspect.signature`` and the docs list what the core
    accepts (python/tests/test_navcal.py checks the ``.pyi`` stubs against the schemas)."""

    def wrap(fn):
        target = fn.__init__ if isinstance(fn, type) else fn
        sig = inspect.signature(target)
        base = [p for p in sig.parameters.values() if p.kind != p.VAR_KEYWORD]
        opts = [
            inspect.Parameter(o["name"], inspect.Parameter.KEYWORD_ONLY, default=o["default"])
            for o in schema
            if o["name"] not in exclude
        ]
        # Private keywords (``_core``) are not shown.
        base = [p for p in base if not p.name.startswith("_")]
        target.__signature__ = sig.replace(parameters=base + opts)
        lines = [
            f"    ``{o['name']}`` (``{o['flag']}``, default ``{o['default']!r}``): "
            + " ".join(o["help"].split())
            for o in schema
            if o["name"] not in exclude
        ]
        fn.__doc__ = (fn.__doc__ or "") + f"\n\n    {heading}:\n\n" + "\n".join(lines) + "\n"
        return fn

    return wrap
