"""Check that a branch changed only docstrings: compare each changed .py file's AST, docstrings stripped.

Usage: python scripts/docstring_only_diff.py [BASE]   (BASE default: the merge base with main)
Prints one line per changed file outside tests/ (new files are listed, not compared) and exits 1
if any existing file's code differs.
"""

from __future__ import annotations

import ast
import subprocess
import sys


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], capture_output=True, text=True, check=True).stdout


def without_docstrings(source: str) -> str:
    """ast.dump of `source` with every module, class and function docstring removed."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree)


def main() -> int:
    base = sys.argv[1] if len(sys.argv) > 1 else _git("merge-base", "main", "HEAD").strip()
    files = [f for f in _git("diff", "--name-only", base, "--", "*.py").split() if not f.startswith("tests/")]
    differ = 0
    for f in files:
        try:
            old = _git("show", f"{base}:{f}")
        except subprocess.CalledProcessError:
            print(f"{f}: new file (not compared)")
            continue
        with open(f, encoding="utf-8") as fh:
            same = without_docstrings(old) == without_docstrings(fh.read())
        differ += not same
        print(f"{f}: {'same code' if same else 'CODE DIFFERS'}")
    print(f"{len(files)} files compared, {differ} with code changes")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
