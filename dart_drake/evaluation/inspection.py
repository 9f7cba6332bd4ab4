"""Graphviz inspection of stations and closed loops."""

import shutil
import subprocess
from pathlib import Path

from dart_drake.objects import ConfigError


def build_for_inspection(scenario, method: str = "pmpc"):
    """The Diagram `dart-drake diagram` draws: the closed loop, or the station alone."""
    if method == "none":
        from dart_drake.station import MakeTrayStation
        return MakeTrayStation(scenario)
    from dart_drake.closed_loop import MakeClosedLoop
    return MakeClosedLoop(scenario, method).diagram


def write_diagram(scenario, out: Path, method: str = "pmpc", max_depth: int = 1) -> list:
    """Writes `out` (.dot) and, when Graphviz's `dot` is installed, .svg and .png beside it.

    Returns:
        The paths written.
    """
    out = Path(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"cannot create output directory {str(out.parent)!r}: {e}") from e
    diagram = build_for_inspection(scenario, method)
    text = diagram.GetGraphvizString(max_depth=max_depth)
    out.write_text(text)
    written = [out]
    dot = shutil.which("dot")
    if dot:
        for fmt in ("svg", "png"):
            target = out.with_suffix(f".{fmt}")
            subprocess.run([dot, f"-T{fmt}", str(out), "-o", str(target)], check=True)
            written.append(target)
    return written
