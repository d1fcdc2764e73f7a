"""The README's Python example runs as printed: each comment line after a `print` is what it
prints."""

from __future__ import annotations

import contextlib
import io
import os

from conftest import REPO


def readme_example() -> str:
    text = (REPO / "README.md").read_text()
    section = text[text.index("## From Python") :]
    start = section.index("```python\n") + len("```python\n")
    return section[start : section.index("```", start)]


def test_readme_example_prints_what_it_says() -> None:
    code = readme_example()
    lines = code.splitlines()
    expected = [
        line[2:]
        for prev, line in zip(lines, lines[1:])
        if line.startswith("# ") and prev.lstrip().startswith("print(")
    ]
    assert len(expected) == 2, expected
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(REPO)
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    assert out.getvalue().splitlines() == expected
