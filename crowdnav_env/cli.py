"""Command lines from dataclasses (cleanrl style): each field a ``--flag``, its docstring the help.

Shared by ``crowdmac.train`` and ``agents.train`` so that both CLIs behave the same way.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
from typing import Any, Sequence


def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings of a dataclass: the string literal right under each field."""
    body = ast.parse(inspect.getsource(cls)).body[0].body  # type: ignore[attr-defined]
    docs = {}
    for a, b in zip(body, body[1:]):
        if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant):
            docs[a.target.id] = str(b.value.value)  # type: ignore[union-attr]
    return docs


def parse_dataclass(cls: type, argv: Sequence[str] | None = None, description: str = "") -> Any:
    """``--field-name value`` for every field of ``cls``; booleans take ``--x / --no-x``."""
    ap = argparse.ArgumentParser(description=description, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else None
        if isinstance(default, bool):
            ap.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=docs.get(f.name, ""))
        else:
            ap.add_argument(flag, type=type(default) if default is not None else str, default=default,
                            help=docs.get(f.name, ""))
    return cls(**vars(ap.parse_args(argv)))
