"""The README's commands, as written: every ``cubecorr`` line parses with the CLI's own parser,
every subcommand it names answers ``--help`` with exit 0, every file it names exists, and every
``make`` target it names is in the Makefile. Subcommands that are not built yet may appear only
on a line that says they are coming.

What it adds: a README that drifts from the CLI (a renamed flag, a removed file, a subcommand
documented before it lands) fails here instead of in a newcomer's shell.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

import ground.cli as cli

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
SHELL_LANGUAGES = {"", "sh", "bash", "console", "shell"}
INLINE = re.compile(r"`((?:\.venv/bin/)?(?:cubecorr|make|python|\.venv/bin/python) [^`]+)`")


def fenced_blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced code block, fences paired in order."""
    blocks, lang, body = [], None, []
    for line in text.splitlines():
        if line.startswith("```"):
            if lang is None:
                lang, body = line[3:].strip(), []
            else:
                blocks.append((lang, "\n".join(body) + "\n"))
                lang = None
        elif lang is not None:
            body.append(line)
    assert lang is None, "unclosed code fence"
    return blocks


def shell_lines() -> list[str]:
    """Commands of the README's shell blocks (continuations joined, prompts and output lines
    dropped: a block with ``$ `` prompts keeps only the prompted lines) and its inline
    ``cubecorr``/``make``/``python`` spans."""
    lines: list[str] = []
    for lang, block in fenced_blocks(README):
        if lang not in SHELL_LANGUAGES:
            continue
        text = block.replace("\\\n", " ")
        raw = text.splitlines()
        if any(line.startswith("$ ") for line in raw):
            raw = [line[2:] for line in raw if line.startswith("$ ")]
        lines += [line.strip() for line in raw if line.strip()]
    lines += INLINE.findall(README)
    return lines


def tokens(line: str) -> list[str]:
    return shlex.split(line, comments=True)


def cubecorr_commands() -> list[list[str]]:
    """Command lines: shell-block lines, and inline spans with arguments (a bare
    ```cubecorr plan``` in prose names the subcommand; its --help is still checked)."""
    out = [t for t in map(tokens, shell_lines()) if t and Path(t[0]).name == "cubecorr"]
    return [t for t in out if len(t) > 2 or " ".join(t) not in INLINE_NAMES]


INLINE_NAMES = {m for m in re.findall(r"`((?:\.venv/bin/)?cubecorr \w+)`", README)}


COMMANDS = cubecorr_commands()
COMING = {m for line in README.splitlines() if "coming" in line
          for m in re.findall(r"`cubecorr (\w+)`", line)}


def test_the_readme_has_commands():
    assert len(COMMANDS) >= 10
    assert {"make demo", "make test"} <= {" ".join(t) for t in map(tokens, shell_lines())}


def test_every_built_subcommand_is_in_the_readme():
    named = {t[1] for t in COMMANDS if len(t) > 1}
    assert set(cli.COMMANDS) <= named | COMING, set(cli.COMMANDS) - named - COMING


def test_unbuilt_subcommands_are_marked_coming():
    assert NAMED - set(cli.COMMANDS) <= COMING, NAMED - set(cli.COMMANDS) - COMING


#: Every subcommand the README names in a command or a code span.
NAMED = {t[1] for t in map(tokens, shell_lines()) if len(t) > 1 and Path(t[0]).name == "cubecorr"}


@pytest.mark.parametrize("sub", sorted(NAMED & set(cli.COMMANDS)))
def test_help_exits_0(sub, capsys):
    with pytest.raises(SystemExit) as ex:
        cli.main([sub, "--help"])
    assert ex.value.code == 0
    assert f"cubecorr {sub}" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [t[1:] for t in COMMANDS if len(t) > 1 and t[1] in cli.COMMANDS],
                         ids=lambda a: " ".join(a)[:60])
def test_each_command_line_parses(argv, capsys):
    args = cli.build_parser().parse_args(argv)  # exits 2 (one line) on a bad flag
    assert args.command == argv[0]
    for arg in argv[1:]:
        if arg.endswith((".toml", ".py")) and not arg.startswith("-"):
            assert (ROOT / arg).is_file(), arg


def test_python_and_make_lines_name_what_exists():
    targets = set(re.findall(r"^([a-z][\w-]*):", (ROOT / "Makefile").read_text(), re.MULTILINE))
    for t in map(tokens, shell_lines()):
        if not t:
            continue
        if t[0] == "make":
            assert set(t[1:]) <= targets, t
        elif Path(t[0]).name == "python":
            script = t[3] if t[1:3] == ["-m", "pytest"] else t[1]
            assert (ROOT / script).is_file(), t
