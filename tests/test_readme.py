"""The README's two set-up commands are exactly what CI runs."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_commands():
    text = (ROOT / "README.md").read_text()
    setup = text.split("## Set-up", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.+?)\n```", setup, flags=re.S)


def test_readme_has_exactly_two_setup_commands_and_ci_runs_them():
    cmds = readme_commands()
    assert len(cmds) == 2, cmds
    assert all("\n" not in c for c in cmds)
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    for c in cmds:
        assert c in ci, f"{c!r} is not a line of .ci/run"


def test_documents_linked_from_the_readme_exist():
    text = (ROOT / "README.md").read_text()
    for link in re.findall(r"\]\(((?:docs|examples)/[^)#]+)\)", text):
        assert (ROOT / link).exists(), link


def test_readme_scripting_example_runs(tmp_path, monkeypatch, capsys):
    import matplotlib

    matplotlib.use("Agg")
    text = (ROOT / "README.md").read_text()
    block = text.split("## Scripting", 1)[1].split("```python\n", 1)[1].split("\n```", 1)[0]
    monkeypatch.chdir(ROOT)
    code = compile(block.replace('plt.savefig("fr.png")', f'plt.savefig({str(tmp_path / "fr.png")!r})'),
                   "README.md", "exec")
    exec(code, {"__name__": "readme"})
    out = capsys.readouterr().out.splitlines()
    assert any(line.startswith("period-doubling") for line in out)
    assert out[-1].startswith("2 ")  # the integrated motion is 2T
    assert (tmp_path / "fr.png").stat().st_size > 10000
