"""Writing results: JSON with non-finite numbers as null, files written atomically, and
the check every command makes, before it starts, that it can write where it was told to."""

import json
import math
import os
from pathlib import Path

import numpy as np

from dart_drake.scenario import ConfigError


def json_safe(value):
    """`value` (dicts, lists, tuples, numbers, numpy scalars, ...) as plain JSON data: lists
    for tuples, Python numbers for numpy scalars, None for inf and nan."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return json_safe(value.item())
    return value


def write_atomic(path, data: bytes | str) -> None:
    """Writes `data` to `path` through a hidden temporary file and a rename, so that a
    reader never sees half a file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    if isinstance(data, str):
        data = data.encode()
    tmp.write_bytes(data)
    tmp.replace(path)


def write_text(path, text: str, what: str = "file") -> Path:
    """`write_atomic` after creating the parent directories.

    Raises:
        ConfigError: the file cannot be written (the message names `what` and the path).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, text)
    except OSError as e:
        raise ConfigError(f"{what} {str(path)!r} is not writable: {e}") from e
    return path


def write_json(path, data, what: str = "file", *, indent: int = 2) -> Path:
    """Writes `json_safe(data)` as sorted, indented JSON (`write_text`)."""
    return write_text(path, json.dumps(json_safe(data), indent=indent, sort_keys=True) + "\n",
                      what)


def read_json(path):
    """The JSON data in `path`, or None if it is missing or unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def check_writable(path, what: str, *, directory: bool = False) -> None:
    """Raises ConfigError unless a file can be written at `path` (or, with `directory`,
    inside the directory `path`), creating the directories on the way: checked before a
    long run, not after it.

    The message is ``{what} {path!r} is not writable: {reason}``.
    """
    if not path:
        return
    path = Path(path)
    folder = path if directory else path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write_test.{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise ConfigError(f"{what} {str(path)!r} is not writable: {e}") from e
