"""The README's and docs' Python examples run as written."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _blocks(path: Path) -> str:
    text = path.read_text()
    return "\n".join(re.findall(r"```python\n(.*?)```", text, flags=re.S))


@pytest.mark.parametrize(
    "doc", ["README.md", "docs/core.md", "docs/components.md", "docs/studies.md"]
)
def test_examples_run(doc, capsys):
    code = _blocks(ROOT / doc)
    assert code.strip(), f"{doc} has no python example"
    exec(compile(code, doc, "exec"), {"__name__": "__doc_example__"})
