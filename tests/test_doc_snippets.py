"""Every fenced Python snippet of README.md and docs/*.md runs as written.

The snippets of one document run in order in one namespace (a later snippet may use what an
earlier one defined, as a reader would), in a scratch directory where ``models/`` is the
shipped models folder, so relative paths such as ``"models/al_shyyab_2005.toml"`` and
written outputs (``"build/c"``, ``"out/..."``) work as in a checkout.  A document whose
snippets take minutes says so with ``<!-- snippets: slow -->`` (the test is then marked
slow); a block that is not Python to run (a signature list) is fenced ``text``, not
``python``.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```python\n(.*?)^```$", flags=re.S | re.M)


def snippets(path: Path) -> list[tuple[int, str]]:
    """(first line number, code) of every ```python block of a document."""
    text = path.read_text()
    return [(text[: m.start()].count("\n") + 2, m.group(1)) for m in FENCE.finditer(text)]


def _params():
    out = []
    for doc in DOCUMENTS:
        if not snippets(doc):
            continue
        slow = "<!-- snippets: slow -->" in doc.read_text()
        out.append(pytest.param(doc, id=str(doc.relative_to(ROOT)), marks=[pytest.mark.slow] if slow else []))
    return out


@pytest.mark.parametrize("doc", _params())
def test_snippets_run(doc: Path, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    (tmp_path / "models").symlink_to(ROOT / "models", target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": f"snippets_of_{doc.stem}"}
    try:
        for line, code in snippets(doc):
            # compiled with the document's name and line numbers, so a failure points at the snippet
            exec(compile("\n" * (line - 1) + code, str(doc), "exec"), namespace)
    finally:
        plt.close("all")
    assert os.getcwd() == str(tmp_path)


def test_the_snippet_finder_sees_every_python_fence():
    """A ```python fence that the pattern misses (e.g. indented) would never be run."""
    for doc in DOCUMENTS:
        opened = doc.read_text().count("```python")
        assert opened == len(snippets(doc)), f"{doc.name}: {opened} python fences, {len(snippets(doc))} found"
