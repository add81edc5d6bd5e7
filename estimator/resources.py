"""Where the project's files are: the shipped ``assets/`` and ``scenes/`` of a checkout, or their
copies inside an installed wheel (``estimator/_data/``, see pyproject.toml), and the cache of
files the project makes once and reuses (``~/.cache/aae-teleop``; each user of it takes one
named subfolder: ``datasets`` for converted datasets, unless ``$AAE_DATA_CACHE`` names another
folder, ``objects`` for the convex parts of mesh files, and ``recordings`` for sets of recordings
made once and scored many times)."""

from __future__ import annotations

from pathlib import Path

from estimator.errors import EstimatorError

_PACKAGE = Path(__file__).resolve().parent


def _root(name: str) -> Path:
    checkout = _PACKAGE.parent / name
    if (_PACKAGE.parent / "pyproject.toml").is_file() and checkout.is_dir():
        return checkout
    installed = _PACKAGE / "_data" / name
    if installed.is_dir():
        return installed
    raise EstimatorError(
        f"cannot find the project's {name}/ folder (looked in {checkout} and {installed})"
    )


def asset_path(*parts: str) -> Path:
    """A path under ``assets/`` (it need not exist)."""
    return _root("assets").joinpath(*parts)


def scene_path(*parts: str) -> Path:
    """A path under ``scenes/`` (it need not exist)."""
    return _root("scenes").joinpath(*parts)


def cache_path(*parts: str) -> Path:
    """A path under the project's cache folder, ``~/.cache/aae-teleop`` (it need not exist)."""
    return Path.home().joinpath(".cache", "aae-teleop", *parts)


__all__ = ["asset_path", "cache_path", "scene_path"]
