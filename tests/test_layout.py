"""The project's floor plan holds: packages import only the layers below them, the numpy and
data layers stay free of torch, no package holds most of the code, benchmarks use the
library (not the tests)."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LAYERS = {
    "fabco_envs": 0,
    "fabco_feasibility": 1,
    "fabco_datasets": 2,
    "fabco_demonstrators": 2,
    "fabco_hub": 3,
    "fabco_dynamics": 4,
    "fabco_policies": 5,
    "fabco_pipelines": 6,
    "fabco_study": 7,
}
"""Each package's floor: it may import packages on lower floors only."""
TORCH_FREE = ("fabco_envs", "fabco_feasibility", "fabco_datasets", "fabco_demonstrators")
TORCH_FREE_MODULES = ("fabco_hub/http.py", "fabco_hub/datasets.py")
LARGEST_SHARE = 0.20


def _imports(path: Path) -> list[str]:
    """Every module ``path`` imports, at module level or inside functions."""
    names = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
        elif isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
    return names


def _files(package: str) -> list[Path]:
    return sorted((REPO / package).rglob("*.py"))


def test_every_package_is_on_a_floor() -> None:
    packages = {p.name for p in REPO.glob("fabco_*") if (p / "__init__.py").is_file()}
    assert packages == set(LAYERS)


@pytest.mark.parametrize("package", list(LAYERS))
def test_a_package_imports_only_the_floors_below(package: str) -> None:
    upward = [
        f"{path.relative_to(REPO)} imports {name}"
        for path in _files(package)
        for name in _imports(path)
        if (top := name.split(".")[0]) in LAYERS
        and top != package
        and LAYERS[top] >= LAYERS[package]
    ]
    assert upward == []


def test_the_numpy_and_data_layers_do_not_import_torch() -> None:
    paths = [p for package in TORCH_FREE for p in _files(package)]
    paths += [REPO / name for name in TORCH_FREE_MODULES]
    found = [
        f"{path.relative_to(REPO)} imports {name}"
        for path in paths
        for name in _imports(path)
        if name.split(".")[0] == "torch" or name == "safetensors.torch"
    ]
    assert found == []


def test_the_feasibility_maths_loads_without_torch() -> None:
    code = (
        "import sys, fabco_feasibility.scores, fabco_feasibility.arm_kinematics, "
        "fabco_hub.http; print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_no_package_holds_more_than_a_fifth_of_the_code() -> None:
    lines = {p: sum(len(f.read_text().splitlines()) for f in _files(p)) for p in LAYERS}
    total = sum(lines.values())
    assert {p: n / total for p, n in lines.items() if n / total > LARGEST_SHARE} == {}


def test_benchmarks_use_the_library_not_the_tests() -> None:
    reaching = [
        str(path.relative_to(REPO))
        for path in sorted((REPO / "benchmarks").glob("*.py"))
        if re.search(r"sys\.path\.(insert|append)", path.read_text())
        or any(name.split(".")[0] in {"tests", "support"} for name in _imports(path))
    ]
    assert reaching == []
