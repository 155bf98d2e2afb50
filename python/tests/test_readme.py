"""The Python page of the docs runs as written (from the top of the checkout)."""

import os
import re

from conftest import ROOT


def test_the_python_page_examples_run_as_written(shared, monkeypatch):
    page = (ROOT / "docs/python.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", page, flags=re.S)
    assert blocks, "no python block in docs/python.md"
    monkeypatch.chdir(ROOT)
    for block in blocks:
        exec(compile(block, "docs/python.md", "exec"), {"__name__": "readme"})
    assert os.getcwd() == str(ROOT)
