"""Every `marl-evo ...` command the project shows a reader parses with the command line's own parser.

Commands are taken from README.md and docs/*.md (fenced and indented code blocks, and inline code spans
that start with ``marl-evo ``) and from the comment lines of policies/*.toml, curricula/*.toml and
envs/**/*.toml. The text is read as a person would type it: shell chains (``&&``, ``||``, ``|``, ``;``)
give their marl-evo part, trailing ``# comments`` and ``...`` ellipses are dropped, ``\\`` continues a
line, ``[--optional part]`` brackets are dropped (their content kept), choices written ``a|b|c`` give
one command per choice, and shell variables set on the same line (``G=...;``, ``for s in a b c; do``)
are expanded. Placeholders in capitals (SPEC, FILE, DIR, N, ...) stand for any value: where the option
takes a number a number is put in, where it takes one of a few choices the first choice; a placeholder
sub-command (``marl-evo COMMAND --help``) stands for every sub-command. A command named alone
(``marl-evo matrix`` in a sentence) is a mention: its name must be a sub-command.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import pytest

from marl_evo.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
MIN_COMMANDS = 30

PLACEHOLDER = re.compile(r"^[A-Z][A-Z0-9_]*$")
ASSIGNMENT = re.compile(r"^([A-Za-z_]\w*)=(\S*)$")
FOR_LOOP = re.compile(r"^for\s+([A-Za-z_]\w*)\s+in\s+(.+)$")
VARIABLE = re.compile(r"\$\{?([A-Za-z_]\w*)\}?")
CHAIN = re.compile(r"\s*(?:&&|\|\||;|\s\|\s)\s*")
KEYWORDS = ("do ", "then ", "else ", "time ", "$ ")


@dataclass(frozen=True)
class Shown:
    """A marl-evo command as shown in a file: where, and its text after ``marl-evo``."""

    path: str
    line: int
    text: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: marl-evo {self.text}"


# ------------------------------------------------------------------------------- finding commands


def _strip_comment(text: str) -> str:
    """Drop a shell comment: a ``#`` at the start or after whitespace, outside quotes."""
    quote = None
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or text[i - 1].isspace()):
            return text[:i].rstrip()
    return text


def _segments(text: str) -> list[str]:
    """The commands of a shell line, in order (split at ``&&``, ``||``, ``;`` and spaced ``|``)."""
    return [s.strip() for s in CHAIN.split(text) if s.strip()]


def _commands_in_shell(text: str) -> list[str]:
    """The marl-evo commands of one logical shell line (continuations joined), variables expanded:
    each as the text after ``marl-evo``."""
    text = _strip_comment(text)
    env: dict[str, list[str]] = {}
    found = []
    for segment in _segments(text):
        changed = True
        while changed:  # `do marl-evo ...`, `$ marl-evo ...`
            changed = False
            for word in KEYWORDS:
                if segment.startswith(word):
                    segment, changed = segment[len(word):].lstrip(), True
        if m := ASSIGNMENT.match(segment):
            env[m.group(1)] = [m.group(2)]
            continue
        if m := FOR_LOOP.match(segment):
            env[m.group(1)] = m.group(2).split()
            continue
        if not segment.startswith("marl-evo "):
            continue
        names = sorted(set(VARIABLE.findall(segment)) & set(env))
        for values in itertools.product(*(env[n] for n in names)):
            expanded = segment
            for _ in range(3):  # a variable's value may name another (`wp+$G`)
                for name, value in zip(names, values):
                    expanded = re.sub(r"\$\{?" + name + r"\b\}?", value, expanded)
            found.append(expanded[len("marl-evo "):])
    return found


def _logical_lines(lines: list[tuple[int, str]]) -> list[tuple[int, str]]:
    """Join ``\\``-continued lines; each joined line keeps the number of its first line."""
    out: list[tuple[int, str]] = []
    pending: tuple[int, str] | None = None
    for number, line in lines:
        if pending is not None:
            number, line = pending[0], pending[1] + " " + line.strip()
            pending = None
        if line.rstrip().endswith("\\"):
            pending = (number, line.rstrip()[:-1].rstrip())
            continue
        out.append((number, line))
    if pending is not None:
        out.append(pending)
    return out


def _code_spans(text: str, first_line: int = 1) -> list[tuple[int, str]]:
    """Inline code spans (single backticks, possibly across lines) and the line each starts on."""
    spans = []
    for m in re.finditer(r"(?<!`)`([^`]+)`(?!`)", text):
        line = first_line + text.count("\n", 0, m.start())
        spans.append((line, " ".join(m.group(1).split())))
    return spans


def _from_span(span: str) -> list[str]:
    """A code span's marl-evo commands (only spans that start with ``marl-evo ``); Markdown tables
    escape a bar as ``\\|``."""
    span = span.replace("\\|", "|")
    if not span.startswith("marl-evo "):
        return []
    return _commands_in_shell(span)


def markdown_commands(path: Path) -> list[Shown]:
    rel = str(path.relative_to(ROOT))
    lines = path.read_text(encoding="utf-8").splitlines()
    found: list[Shown] = []
    prose: list[tuple[int, str]] = []  # (line number, text) outside code blocks
    block: list[tuple[int, str]] | None = None
    fence = ""
    for number, line in enumerate(lines, start=1):
        stripped = line.lstrip()
        if block is not None:
            if stripped.startswith(fence) and not stripped[len(fence):].strip():
                for at, logical in _logical_lines(block):
                    found += [Shown(rel, at, c) for c in _commands_in_shell(logical.strip())]
                block = None
            else:
                block.append((number, line))
            continue
        if m := re.match(r"(`{3,}|~{3,})", stripped):
            block, fence = [], m.group(1)
            continue
        prose.append((number, line))
    # indented code blocks (four spaces after a blank line or another indented line)
    indented: list[tuple[int, str]] = []
    previous_blank = True
    in_indented = False
    rest: list[tuple[int, str]] = []
    for number, line in prose:
        if line.startswith("    ") and (previous_blank or in_indented) and line.strip():
            in_indented = True
            indented.append((number, line))
        else:
            if line.strip():
                in_indented = False
            rest.append((number, line))
        previous_blank = not line.strip()
    for at, logical in _logical_lines(indented):
        found += [Shown(rel, at, c) for c in _commands_in_shell(logical.strip())]
    # inline code spans, paragraph by paragraph (a span may run over a line break)
    paragraph: list[tuple[int, str]] = []
    for number, line in [*rest, (len(lines) + 1, "")]:
        if line.strip():
            paragraph.append((number, line))
            continue
        if paragraph:
            start = paragraph[0][0]
            text = "\n".join(item[1] for item in paragraph)
            # line numbers: map the offset's line within the paragraph to its file line
            numbers = [item[0] for item in paragraph]
            for at, span in _code_spans(text, 0):
                found += [Shown(rel, numbers[at] if at < len(numbers) else start, c) for c in _from_span(span)]
            paragraph = []
    return found


def toml_commands(path: Path) -> list[Shown]:
    """Commands in a TOML file's comment lines: its code spans if it has any (a span may continue on
    the next comment line), else the line's text from ``marl-evo``."""
    rel = str(path.relative_to(ROOT))
    comments = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        stripped = line.strip()
        if stripped.startswith("#"):
            comments.append((number, stripped.lstrip("#").strip()))
        elif "#" in line and "marl-evo " in line.split("#", 1)[1]:
            comments.append((number, line.split("#", 1)[1].strip()))
        else:
            comments.append((number, None))
    found: list[Shown] = []
    i = 0
    while i < len(comments):
        number, text = comments[i]
        i += 1
        if text is None or "marl-evo " not in text:
            continue
        if "`" in text:
            joined = text
            while joined.count("`") % 2 and i < len(comments) and comments[i][1] is not None:
                joined += " " + comments[i][1]
                i += 1
            for _, span in _code_spans(joined):
                found += [Shown(rel, number, c) for c in _from_span(span)]
        else:
            command = text[text.index("marl-evo "):]
            found += [Shown(rel, number, c) for c in _commands_in_shell(command)]
    return found


def shown_commands() -> list[Shown]:
    found: list[Shown] = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        found += markdown_commands(path)
    tomls = [*sorted((ROOT / "policies").glob("*.toml")), *sorted((ROOT / "curricula").glob("*.toml")),
             *sorted((ROOT / "envs").rglob("*.toml"))]
    for path in tomls:
        found += toml_commands(path)
    return found


# ------------------------------------------------------------------------------- reading a command


def _sub_parsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _words(text: str) -> list[str]:
    """The command's words: ellipses and optional-part brackets dropped, quotes as the shell reads them."""
    text = re.sub(r"\[\s*\.\.\.\s*\]|\.\.\.|…", " ", text)
    text = text.replace("[", " ").replace("]", " ")
    return shlex.split(text)


def _choices_expanded(words: list[str]) -> list[list[str]]:
    """One word list per choice of every ``a|b|c`` word."""
    options = [w.split("|") if "|" in w and all(w.split("|")) else [w] for w in words]
    return [list(p) for p in itertools.product(*options)]


def _fill_placeholders(sub: argparse.ArgumentParser, words: list[str]) -> list[str]:
    """Put a number where a numeric option's value is a placeholder, and the first choice where an
    option or a positional argument with choices has one."""
    positionals = [a for a in sub._actions if not a.option_strings]
    out, k, i = [], 0, 0
    while i < len(words):
        word = words[i]
        i += 1
        if word.startswith("-") and len(word) > 1:
            name, eq, value = word.partition("=")
            action = sub._option_string_actions.get(name)
            if action is None or action.nargs == 0:
                out.append(word)
                continue
            if eq:
                out.append(f"{name}={_filled(action, value)}")
                continue
            out.append(word)
            if i < len(words):
                out.append(_filled(action, words[i]))
                i += 1
            continue
        if k < len(positionals):
            action = positionals[k]
            out.append(_filled(action, word))
            if action.nargs not in ("+", "*", argparse.REMAINDER):
                k += 1
        else:
            out.append(word)
    return out


def _filled(action: argparse.Action, value: str) -> str:
    if not PLACEHOLDER.match(value):
        return value
    if action.choices:
        return str(next(iter(action.choices)))
    if action.type in (int, float):
        return "1"
    return value


def argument_lists(parser: argparse.ArgumentParser, text: str) -> list[list[str]]:
    """The argument lists a shown command stands for."""
    subs = _sub_parsers(parser)
    lists = []
    for words in _choices_expanded(_words(text)):
        if words and PLACEHOLDER.match(words[0]) and words[0] not in subs:  # `marl-evo COMMAND --help`
            lists += [[name, *words[1:]] for name in subs]
        elif words and words[0] in subs:
            lists.append([words[0], *_fill_placeholders(subs[words[0]], words[1:])])
        else:
            lists.append(words)
    return lists


def parse_error(parser: argparse.ArgumentParser, argv: list[str]) -> str | None:
    """None if the parser accepts ``argv`` (``--help`` included), else what it said."""
    err, out = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            parser.parse_args(argv)
    except SystemExit as exc:
        if exc.code not in (0, None):
            return err.getvalue().strip().splitlines()[-1] if err.getvalue().strip() else f"exit {exc.code}"
    return None


# ------------------------------------------------------------------------------- the tests

SHOWN = shown_commands()


@pytest.fixture(scope="module")
def parser() -> argparse.ArgumentParser:
    return build_parser()


def test_finds_the_commands():
    assert len(SHOWN) >= MIN_COMMANDS, f"only {len(SHOWN)} marl-evo commands found: {[str(c) for c in SHOWN]}"
    files = {c.path for c in SHOWN}
    assert "README.md" in files and any(f.startswith("docs/") for f in files)
    assert any(f.endswith(".toml") for f in files)


def test_every_sub_command_is_shown_in_the_readme(parser):
    shown = {c.text.split()[0] for c in SHOWN if c.path == "README.md" and c.text.split()}
    missing = sorted(set(_sub_parsers(parser)) - shown)
    assert not missing, f"README.md shows no command for: {missing}"


@pytest.mark.parametrize("shown", SHOWN, ids=[f"{c.path}:{c.line}" for c in SHOWN])
def test_shown_command_parses(parser, shown):
    words = shown.text.split()
    if len(words) == 1 and not words[0].startswith("-"):  # a mention by name (`marl-evo study` ran ...)
        assert words[0] in _sub_parsers(parser), f"{shown}\n  no such command: {words[0]}"
        return
    for argv in argument_lists(parser, shown.text):
        error = parse_error(parser, argv)
        assert error is None, f"{shown}\n  read as: marl-evo {shlex.join(argv)}\n  {error}"


def test_reader_handles_the_forms_in_use(parser):
    """The reading rules themselves, on the forms the files use."""
    assert _commands_in_shell('pip install -e ".[dev]" && marl-evo demo') == ["demo"]
    assert _commands_in_shell("marl-evo bench --threads 1   # one thread") == ["bench --threads 1"]
    assert _commands_in_shell("G=x; for s in a b; do marl-evo experiment $s --policies wp+$G; done") == [
        "experiment a --policies wp+x", "experiment b --policies wp+x"]
    assert _logical_lines([(1, "marl-evo sensitivity --out O \\"), (2, "    --sweep 0")]) == [
        (1, "marl-evo sensitivity --out O --sweep 0")]
    assert argument_lists(parser, "experiment static|dynamic --policies SPEC --out DIR [--gif]") == [
        ["experiment", "static", "--policies", "SPEC", "--out", "DIR", "--gif"],
        ["experiment", "dynamic", "--policies", "SPEC", "--out", "DIR", "--gif"]]
    assert argument_lists(parser, "sensitivity-compare DIR DIR [...] --out DIR") == [
        ["sensitivity-compare", "DIR", "DIR", "--out", "DIR"]]
    assert argument_lists(parser, "ceiling --episodes N --seed S")[0] == ["ceiling", "--episodes", "1", "--seed", "1"]
    assert parse_error(parser, ["evaluate", "--episodes", "2"]) is not None  # --policy is required
    assert parse_error(parser, ["no-such-command"]) is not None
