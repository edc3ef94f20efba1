"""Plain data in and out: option dataclasses built from dicts (a TOML file, a saved
``config.json``) with unknown names refused by name, and values made ready for JSON
(which has no NaN or infinity).

Layer 0: imports nothing of mldenv.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import uuid
from collections.abc import Mapping
from typing import Any, ClassVar, Self, cast

__all__ = ["Options", "json_ready", "write_text_atomic"]


class Options:
    """A dataclass of options that reads and writes itself as a plain dict."""

    #: What the options are called in errors ("training options").
    KIND: ClassVar[str] = "options"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(cast(Any, self))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """The options named in ``d``; ``ValueError`` naming any unknown ones."""
        names = {f.name for f in dataclasses.fields(cast(Any, cls))}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown {cls.KIND} {unknown}; known: {sorted(names)}")
        return cls(**d)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Writes ``text`` to a temporary file renamed into place: whole or not at all, so a
    run killed while writing leaves no half file that a reader (or a resumed experiment)
    would take for a finished one."""
    target = os.fspath(path)
    # A name of its own: two writers of one file (a run and its restarted twin) never
    # write into each other's temporary file.
    tmp = f"{target}.{uuid.uuid4().hex}.tmp"
    try:
        with open(tmp, "x") as f:
            f.write(text)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def json_ready(value: Any) -> Any:
    """``value`` with every non-finite float (at any depth of dicts, lists and tuples)
    replaced by None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    return value
