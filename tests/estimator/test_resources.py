from pathlib import Path

from estimator.datasets import CACHE_ENV, cache_root
from estimator.resources import asset_path, cache_path, scene_path


def test_shipped_folders_are_found():
    assert asset_path("hands").is_dir() and scene_path("table.xml").is_file()


def test_one_cache_folder_with_a_subfolder_per_user(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv(CACHE_ENV, raising=False)
    assert cache_path() == tmp_path / ".cache" / "aae-teleop"
    assert cache_path("objects") == cache_path() / "objects"
    assert cache_root() == cache_path("datasets")
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "elsewhere"))
    assert cache_root() == Path(tmp_path / "elsewhere")
