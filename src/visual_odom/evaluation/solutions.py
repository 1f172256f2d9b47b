"""Which file a solution is, what it is called, and which of ``eval``'s options it takes.

A solution is a Python file, or a folder (one student per folder) with ``exercise.py`` inside.
``eval --scale`` reaches a solution only when its file declares a ``--scale`` option (the
reference does); a student's file without one would stop on an argument it does not know.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path
from typing import NamedTuple

from ..cpp import is_cpp
from ..errors import StudentCodeError

EXERCISE_FILE = "exercise.py"
"""The file a student's folder holds."""


class Solution(NamedTuple):
    name: str
    """The folder's name for a folder, the file's stem otherwise; unique within a grade."""
    path: Path
    """The Python file, resolved."""


def solution_file(path: Path) -> Path:
    """The file of a solution given as a file or as a folder with ``exercise.py`` inside."""
    if path.is_dir():
        inside = path / EXERCISE_FILE
        if not inside.is_file():
            raise StudentCodeError(f"{path} has no {EXERCISE_FILE}: give a student's folder or a .py file")
        return inside.resolve()
    if not path.is_file():
        raise StudentCodeError(
            f"solution {path} does not exist; give .py files or folders with {EXERCISE_FILE}"
        )
    return path.resolve()


def resolve_solutions(paths: list[Path]) -> list[Solution]:
    """Files and names of the solutions; a name used twice gets its parent folder's name too."""
    files = [solution_file(p) for p in paths]
    names = [p.name if p.is_dir() else p.stem for p in paths]
    for index, name in enumerate(names):
        if names.count(name) > 1:
            names[index] = f"{files[index].parent.name}-{name}"
    seen: dict[str, int] = {}
    solutions = []
    for name, file in zip(names, files, strict=True):
        seen[name] = seen.get(name, 0) + 1
        solutions.append(Solution(name if seen[name] == 1 else f"{name}-{seen[name]}", file))
    return solutions


_CXX_COMMENT = re.compile(r"//[^\n]*|/\*.*?\*/", re.DOTALL)
_CXX_STRING = re.compile(r'"(?:\\.|[^"\\\n])*"')


def declares_option(path: Path, option: str) -> bool:
    """A string of the file names ``option``: ``parser.add_argument("--scale", …)``, or the
    docstring of a file that hands its arguments on (``reference_ros2.py`` to the odometer node).
    Comments do not count, nor longer options (``--scale-factor``). In a C++ file: a string
    literal outside comments (``std::strcmp(argv[i], "--scale")``)."""
    named = re.compile(re.escape(option) + r"(?![\w-])")
    if is_cpp(path):
        try:
            text = _CXX_COMMENT.sub(" ", path.read_text(errors="replace"))
        except OSError:
            return False
        return any(named.search(literal) for literal in _CXX_STRING.findall(text))
    try:
        tree = ast.parse(path.read_bytes(), str(path))
    except (SyntaxError, ValueError, OSError):
        return False
    return any(
        isinstance(node, ast.Constant) and isinstance(node.value, str) and named.search(node.value)
        for node in ast.walk(tree)
    )


class SolutionOptions(NamedTuple):
    args: tuple[str, ...]
    """What the solution gets in ``sys.argv[1:]``."""
    scale: str
    """The scale policy in words: ``--scale gt``, or ``its own (no --scale option)``."""
    ignored_scale: bool
    """The user chose a scale that the solution has no option for."""


def solution_options(path: Path, scale: str | None) -> SolutionOptions:
    """``--scale`` for a file that declares it (``gt`` unless chosen), nothing otherwise."""
    if declares_option(path, "--scale"):
        chosen = scale or "gt"
        return SolutionOptions(("--scale", chosen), f"--scale {chosen}", False)
    return SolutionOptions((), "its own (no --scale option)", scale is not None)
