"""The README's Python example runs as written, and its first lines give the two commands."""

import pathlib
import re

README = pathlib.Path(__file__).parent.parent / "README.md"


def test_readme_python_example_runs(capsys):
    text = README.read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "ratio to the quintic" in out


def test_readme_starts_with_setup_and_test_commands():
    lines = README.read_text().splitlines()
    first = [l for l in lines[:6] if l.startswith("python3 -m venv")]
    assert len(first) == 2
    assert "jaxdp plan" in first[0]
    assert "pytest" in first[1]
