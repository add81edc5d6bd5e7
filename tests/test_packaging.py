"""The wheel ships the files the code loads, and only those of assets/ and scenes/.

The wheel's data is ``[tool.hatch.build.targets.wheel.force-include]`` of pyproject.toml (a
source folder or file -> its place in the wheel). Building a wheel needs hatchling, which the
test environment does not have, so this reads that table and checks it against the files of
the checkout and the paths the code asks ``estimator.resources`` for (read with ast)."""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOADERS = {"asset_path": "assets", "scene_path": "scenes"}
NOT_SHIPPED = ("assets/previews/", "assets/results/", "assets/recordings/heldout-mug.npz")


def _shipped() -> dict[str, str]:
    """Every file the wheel gets from assets/ and scenes/: source path -> path in the wheel."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    table = config["tool"]["hatch"]["build"]["targets"]["wheel"]["force-include"]
    out = {}
    for src, dst in table.items():
        path = ROOT / src
        assert path.exists(), f"force-include names {src}, which does not exist"
        files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
        for f in files:
            rel = f.relative_to(ROOT).as_posix()
            out[rel] = dst + rel[len(src) :]
    return out


def _string_constants(nodes) -> dict[str, str]:
    return {
        t.id: node.value.value
        for node in nodes
        if isinstance(node, ast.Assign)
        and isinstance(node.value, ast.Constant)
        and isinstance(node.value.value, str)
        for t in node.targets
        if isinstance(t, ast.Name)
    }


def _defaults(func) -> dict[str, str]:
    args = func.args.posonlyargs + func.args.args
    pairs = zip(args[len(args) - len(func.args.defaults) :], func.args.defaults, strict=True)
    return {a.arg: d.value for a, d in pairs if isinstance(d, ast.Constant)}


def _loaded_paths() -> set[str]:
    """The literal paths the package's code passes to ``asset_path`` and ``scene_path``:
    string constants, module-level names bound to one, or a parameter's default."""
    paths = set()
    for file in [*ROOT.glob("estimator/**/*.py"), *ROOT.glob("teleop/**/*.py")]:
        tree = ast.parse(file.read_text())
        module = _string_constants(tree.body)
        scopes = [(tree, module)] + [
            (f, module | _defaults(f))
            for f in ast.walk(tree)
            if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef)
        ]
        for scope, names in scopes:
            for node in ast.walk(scope):
                if not (
                    isinstance(node, ast.Call)
                    and isinstance(node.func, ast.Name)
                    and node.func.id in LOADERS
                    and node.args
                ):
                    continue
                parts = [
                    a.value if isinstance(a, ast.Constant) else names.get(getattr(a, "id", None))
                    for a in node.args
                ]
                if scope is tree and not all(isinstance(p, str) for p in parts):
                    continue  # inside a function: resolved with its parameters' defaults
                assert all(isinstance(p, str) for p in parts), (
                    f"{file.name}:{node.lineno}: {node.func.id} of a computed path; name it here"
                )
                paths.add("/".join([LOADERS[node.func.id], *parts]))
    return paths


def test_the_wheel_ships_what_the_code_loads_and_not_the_pictures():
    shipped = _shipped()
    loaded = _loaded_paths()
    # what the code asks for: the hands, the scene, the checkpoint, the demo recording
    assert {
        "assets/hands",
        "assets/checkpoints/aae-cpu.pt",
        "assets/recordings/demo.npz",
        "scenes/table.xml",
    } <= loaded
    for path in loaded:
        assert any(f == path or f.startswith(path + "/") for f in shipped), f"{path} not shipped"
    # every hand's TOML and the MJCF beside it; the scene
    for f in (ROOT / "assets" / "hands").rglob("*"):
        if f.is_file():
            assert f.relative_to(ROOT).as_posix() in shipped
    # found where estimator.resources looks in an installed package
    for src, dst in shipped.items():
        assert dst == f"estimator/_data/{src}", (src, dst)
    # no file only people read
    for f in shipped:
        assert not f.startswith(NOT_SHIPPED), f"{f} is shipped"
    size = sum((ROOT / f).stat().st_size for f in shipped)
    assert size < 6.5e6, f"{size / 1e6:.1f} MB of data in the wheel"
