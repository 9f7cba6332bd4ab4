"""Graphviz inspection of stations and closed loops (`dart-drake diagram`)."""

import shutil
import subprocess
from pathlib import Path

from dart_drake.scenario import ConfigError

TEXT_SUFFIXES = (".dot", ".gv")
RENDERED_SUFFIXES = (".svg", ".png", ".pdf")
_NO_DOT = ("Graphviz's `dot` is not installed (apt-get install graphviz, or conda/brew "
           "install graphviz)")


def build_for_inspection(scenario, method: str = "pmpc"):
    """The Diagram `dart-drake diagram` draws: the closed loop, or the station alone."""
    if method == "none":
        from dart_drake.station import MakeTrayStation
        return MakeTrayStation(scenario)
    from dart_drake.closed_loop import MakeClosedLoop
    return MakeClosedLoop(scenario, method).diagram


def write_diagram(scenario, out: Path, method: str = "pmpc",
                  max_depth: int = 1) -> tuple[list[Path], str]:
    """Writes the diagram's Graphviz text and, with Graphviz's ``dot``, renderings.

    `out` ending in .dot or .gv: the text there, plus .svg and .png beside it when ``dot``
    is installed. `out` ending in .svg, .png or .pdf: that rendering (``dot`` required,
    checked before anything is built) and the text beside it as .dot.

    Returns:
        (the paths written, a note on what was skipped and why, or "").

    Raises:
        ConfigError: another suffix, a rendering without ``dot``, or an unwritable folder.
    """
    out = Path(out)
    suffix = out.suffix.lower()
    dot = shutil.which("dot")
    if suffix not in TEXT_SUFFIXES + RENDERED_SUFFIXES:
        raise ConfigError(f"--out {str(out)!r} must end in one of "
                          f"{', '.join(TEXT_SUFFIXES + RENDERED_SUFFIXES)}")
    if suffix in RENDERED_SUFFIXES and not dot:
        raise ConfigError(f"--out {str(out)!r}: rendering {suffix[1:].upper()} needs "
                          f"{_NO_DOT}; --out {out.with_suffix('.dot')} writes the text")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"cannot create output directory {str(out.parent)!r}: {e}") from e
    text_file = out if suffix in TEXT_SUFFIXES else out.with_suffix(".dot")
    renders = ([out.with_suffix(".svg"), out.with_suffix(".png")] if suffix in TEXT_SUFFIXES
               else [out])
    diagram = build_for_inspection(scenario, method)
    try:
        text_file.write_text(diagram.GetGraphvizString(max_depth=max_depth))
    except OSError as e:
        raise ConfigError(f"--out {str(text_file)!r} is not writable: {e}") from e
    written = [text_file]
    if not dot:
        return written, (f"skipped {', '.join(p.suffix[1:].upper() for p in renders)}: "
                         f"{_NO_DOT}")
    for target in renders:
        subprocess.run([dot, f"-T{target.suffix[1:].lower()}", str(text_file), "-o",
                        str(target)], check=True)
        written.append(target)
    return written, ""
