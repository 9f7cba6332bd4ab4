"""Model loading: the ``package://dart_drake/...`` package map and generated object models.

``package://dart_drake/`` names the package's data: the Drake package ``models/`` (its
``package.xml``; the xArm7, the tray) and ``assets/`` (scenario presets, policies), in a
checkout and in the installed wheel alike. Drake's parser resolves the model URLs through
`ConfigureParser`; `resolve_package_url` gives the file of any of them (a policy, say).
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from pydrake.multibody.parsing import Parser

XARM7_URL = "package://dart_drake/xarm7/xarm7.urdf"
TRAY_URL = "package://dart_drake/tray/tray.sdf"
#: The shipped LMPC policy (the default of ``PpoAdapterConfig.policy``).
DEFAULT_POLICY_URL = "package://dart_drake/policies/lmpc_policy.pt"
PACKAGE_URL_PREFIX = "package://dart_drake/"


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


def resolve_package_url(url: str) -> Path:
    """The file a ``package://dart_drake/...`` URL names: under ``models/`` when it is
    there, else under ``assets/`` (the two trees hold different top-level folders). The
    file need not exist (the caller reports a missing one with its own field name).

    Raises:
        ValueError: for a URL of another package or without a path.
    """
    if not url.startswith(PACKAGE_URL_PREFIX) or not url[len(PACKAGE_URL_PREFIX):]:
        raise ValueError(f"only {PACKAGE_URL_PREFIX}PATH URLs are known here, got {url!r}")
    relative = Path(url[len(PACKAGE_URL_PREFIX):])
    if relative.is_absolute() or ".." in relative.parts:
        raise ValueError(f"a package URL's path must stay inside the package, got {url!r}")
    model = models_dir() / relative
    return model if model.exists() else assets_dir() / relative
