"""Every `sfbench ...` line in the README's and docs' shell blocks is a command the CLI accepts
(the command exists, every option is known and its value has the right type), parsed without
running; the workflows behind them run in their own tests (reference, pairing, sweep, selftest,
sequential, ...)."""
import re
import shlex
from pathlib import Path

import pytest
import typer

from robustbench_sf.cli import app

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def doc_commands():
    out = []
    for doc in DOCS:
        for block in re.findall(r"```(?:bash|sh)\n(.*?)```", doc.read_text(), flags=re.S):
            text = block.replace("\\\n", " ")
            for line in text.splitlines():
                line = line.split("  #")[0].split(" # ")[0].strip()
                if line.startswith("sfbench ") and "..." not in line and "<" not in line:
                    out.append((doc.name, line))
    return out


COMMANDS = doc_commands()


def test_the_docs_show_commands():
    assert len(COMMANDS) >= 15


@pytest.mark.parametrize("doc, line", COMMANDS, ids=[f"{d}:{c[:60]}" for d, c in COMMANDS])
def test_a_documented_command_parses(doc, line):
    group = typer.main.get_command(app)
    args = shlex.split(line)[1:]
    ctx = type(group).context_class(group, info_name="sfbench")
    cmd, name = group, "sfbench"
    while hasattr(cmd, "get_command"):  # a group (sfbench, sfbench store): walk down
        name, args = args[0], args[1:]
        cmd = cmd.get_command(ctx, name)
        assert cmd is not None, f"{doc}: unknown command {name!r} in {line!r}"
    cmd.make_context(name, list(args), parent=ctx)  # raises on an unknown option or a bad value
