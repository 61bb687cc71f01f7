"""The plant is an implementation of the spec of its own: it imports nothing of the twin."""

import ast
from pathlib import Path

import pytest

PLANT = Path(__file__).resolve().parents[2] / "ked_twin" / "plant"
FORBIDDEN = ("ked_twin.model", "ked_twin.analysis", "ked_twin.close_loop")


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, dotted module) of every import in a file; relative ones resolved to ked_twin.*."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    pkg = ["ked_twin", "plant"]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - (node.level - 1)] if node.level - 1 < len(pkg) else []
                mod = ".".join(base + ([node.module] if node.module else []))
                out.append((node.lineno, mod))
                out += [(node.lineno, f"{mod}.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, node.module or ""))
                out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return out


def _bad(mod: str) -> bool:
    return any(mod == f or mod.startswith(f + ".") for f in FORBIDDEN)


def test_plant_files_found():
    files = sorted(PLANT.glob("*.py"))
    assert {"plant.py", "bagio.py", "kernel.py", "spec.py"} <= {f.name for f in files}


@pytest.mark.parametrize("path", sorted(PLANT.glob("*.py")), ids=lambda p: p.name)
def test_no_twin_import(path):
    bad = [f"{path.name}:{line}: {mod}" for line, mod in _imports(path) if _bad(mod)]
    assert not bad, "the plant imports the twin: " + "; ".join(bad)


def test_the_check_sees_relative_and_absolute_imports(tmp_path):
    f = tmp_path / "x.py"
    for src in ("from ..model import dynamics", "from .. import model",
                "from ..analysis.recording import Recording", "import ked_twin.model.effects",
                "from ked_twin.close_loop import main", "from ked_twin import analysis"):
        f.write_text(src + "\n")
        assert any(_bad(m) for _, m in _imports(f)), src
    for src in ("from .kernel import rhs", "import numpy", "from . import spec"):
        f.write_text(src + "\n")
        assert not any(_bad(m) for _, m in _imports(f)), src
