"""docs/architecture.md's map of the paper's concepts names files and symbols that exist."""

from __future__ import annotations

import ast
import re
from pathlib import Path

from omnikick.kick.parameters import FIELD_SPECS

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "src" / "omnikick"
MAP = ROOT / "docs" / "architecture.md"
SECTIONS = {name.split(".")[0] for name in FIELD_SPECS}


def map_rows() -> list[tuple[str, list[str], list[str]]]:
    """``(concept, files, names)`` of each row of the map's concept table."""
    rows = []
    for line in MAP.read_text(encoding="utf-8").splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) != 3 or not cells[1].startswith("`"):
            continue
        files = re.findall(r"`([\w/]+\.(?:py|toml))`", cells[1])
        read_first = re.sub(r"\([^)]*\)", "", cells[2])  # a parenthesis names a library's function
        rows.append((cells[0], files, re.findall(r"`(\w+(?:\.\w+)?)`", read_first)))
    return rows


def defined_names(path: Path) -> set[str]:
    """Classes, functions, methods and module-level names defined in a Python file."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update(t.id for t in targets if isinstance(t, ast.Name))
    return names


def test_the_map_has_the_papers_concepts() -> None:
    concepts = " ".join(concept for concept, _, _ in map_rows()).lower()
    for concept in ("preview control", "kalman filter", "two-link com", "leg inverse kinematics", "via-point",
                    "kick limits", "cma-es"):
        assert concept in concepts, concept


def test_every_file_and_name_in_the_map_exists() -> None:
    missing = []
    for concept, files, names in map_rows():
        assert files, f"row without a file: {concept}"
        defined: set[str] = set()
        for name in files:
            path = PACKAGE / name
            if not path.is_file():
                missing.append(f"{concept}: {name}")
            elif path.suffix == ".py":
                defined |= defined_names(path)
        for name in names:
            if name.split(".")[0] in SECTIONS:  # a parameter, e.g. balance.com_method
                if name not in FIELD_SPECS:
                    missing.append(f"{concept}: no parameter {name}")
            elif name.split(".")[-1] not in defined:
                missing.append(f"{concept}: {name} in none of {files}")
    assert not missing, "\n".join(missing)
