"""Model loading: the ``package://dart_drake/...`` package map and generated object models."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from pydrake.multibody.parsing import Parser

XARM7_URL = "package://dart_drake/xarm7/xarm7.urdf"
TRAY_URL = "package://dart_drake/tray/tray.sdf"


def _resource_dir(name: str) -> Path:
    # An installed wheel (or an editable install) maps models/ and assets/ to the
    # subpackages dart_drake.models / dart_drake.assets; a bare checkout on sys.path
    # does not, so fall back to the directory beside the package.
    try:
        return Path(str(importlib.resources.files(f"dart_drake.{name}")))
    except ModuleNotFoundError:
        path = Path(__file__).resolve().parent.parent / name
        if not path.is_dir():
            raise FileNotFoundError(
                f"dart_drake {name}/ not found (looked for the dart_drake.{name} package "
                f"and {path})") from None
        return path


def models_dir() -> Path:
    """The directory holding ``package.xml`` (inside the installed package or the checkout)."""
    return _resource_dir("models")


def assets_dir() -> Path:
    """The directory holding scenario presets and policies."""
    return _resource_dir("assets")


def ConfigureParser(parser: Parser) -> None:
    """Registers the ``dart_drake`` package so ``package://dart_drake/...`` URLs resolve."""
    package_map = parser.package_map()
    if not package_map.Contains("dart_drake"):
        package_map.AddPackageXml(str(models_dir() / "package.xml"))
