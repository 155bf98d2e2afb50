"""The README's Python section runs as written (from the project folder)."""

import os
import re

from conftest import ROOT


def test_the_readme_python_examples_run_as_written(shared, monkeypatch):
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python") :]
    section = section[: section.index("\n## ", 1)]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks, "no python block in the README's Python section"
    monkeypatch.chdir(ROOT)
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {"__name__": "readme"})
    assert os.getcwd() == str(ROOT)
