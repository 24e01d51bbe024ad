"""README.md and docs/ stay true to the repository: every relative link resolves (file, and #heading by GitHub's
slug rule), and every `sgmos-tools ...` command they show names a real command with real options of the Typer app.
"""

from __future__ import annotations

import re
import shlex
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Any

import pytest
import typer.main

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]

FENCE = re.compile(
    r"^(?P<indent> {0,3})(?P<mark>`{3,}|~{3,})[^\n]*\n(?P<body>.*?)^(?P=indent)(?P=mark)[ \t]*$", re.M | re.S
)
CODE_SPAN = re.compile(r"(?<!`)`(?!`)(?P<code>[^`\n]+(?:\n[^`\n]+)*?)`(?!`)")
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\((?P<target><[^>]+>|[^)\s]+)(?:\s+\"[^\"]*\")?\)")
REFERENCE = re.compile(r"^ {0,3}\[[^\]]+\]:\s*(?P<target>\S+)", re.M)
HEADING = re.compile(r"^ {0,3}(?P<level>#{1,6})[ \t]+(?P<text>.*?)(?:[ \t]+#+)?[ \t]*$", re.M)
SEPARATORS = {"&&", "||", "|", ";", "&", "|&", ";;"}
WRAPPERS = {"nohup", "time", "exec", "sudo", "env", "then", "do", "else"}
ENTRY = "sgmos-tools"
MODULE_ENTRY = "sgmos_tools.cli.main"  # `python -m sgmos_tools.cli.main ...`, `torchrun ... -m sgmos_tools.cli.main`

# Shown commands that are deliberately not real commands (e.g. an example of an error message). Keep it tiny; each
# entry is the exact command text with the reason beside it.
EXEMPT: dict[str, str] = {}


# ---------------------------------------------------------------------------------------------------------------
# Markdown


def split_fences(text: str) -> tuple[str, list[str]]:
    """The text with every fenced code block blanked (line count kept), and the blocks' bodies."""
    bodies: list[str] = []

    def blank(m: re.Match[str]) -> str:
        bodies.append(m["body"])
        return "\n" * m[0].count("\n")

    return FENCE.sub(blank, text), bodies


def code_spans(prose: str) -> list[str]:
    """Inline code spans of Markdown text without fences (single backticks, a span may wrap across lines)."""
    return [" ".join(m["code"].split()) for m in CODE_SPAN.finditer(prose)]


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: its text lower-cased, punctuation other than - and _ dropped, spaces to -."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # links and images: their text
    text = re.sub(r"<[^>]+>", "", text).strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """Every heading anchor of a Markdown file, duplicates numbered as GitHub does (-1, -2, ...)."""
    prose, _ = split_fences(path.read_text())
    seen: dict[str, int] = {}
    out: set[str] = set()
    for m in HEADING.finditer(prose):
        base = slug(m["text"])
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def link_targets(text: str) -> list[str]:
    """Targets of inline links, images and reference definitions, outside code blocks and code spans."""
    prose, _ = split_fences(text)
    prose = CODE_SPAN.sub("", prose)
    targets = [m["target"].strip("<>") for m in LINK.finditer(prose)]
    return targets + [m["target"].strip("<>") for m in REFERENCE.finditer(prose)]


def check_links(path: Path) -> list[str]:
    """One line per relative link of ``path`` whose file, or whose #anchor in that file, does not exist."""
    problems: list[str] = []
    for target in link_targets(path.read_text()):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):  # http:, https:, mailto: ...
            continue
        file_part, _, anchor = target.partition("#")
        dest = (path.parent / file_part).resolve() if file_part else path
        if not dest.exists():
            problems.append(f"{target}: {dest} does not exist")
        elif anchor and dest.is_file() and dest.suffix == ".md" and anchor.lower() not in anchors(dest):
            problems.append(f"{target}: no heading with anchor #{anchor} in {dest.name}")
    return problems


# ---------------------------------------------------------------------------------------------------------------
# Shown commands


def split_comment(line: str) -> tuple[str, str]:
    """A shell line's code and its comment (from the first # that starts a word outside quotes)."""
    quote = ""
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i], line[i + 1 :]
    return line, ""


def shell_lines(block: str) -> Iterator[str]:
    """Logical lines of a code block: `$ ` prompts stripped, backslash continuations joined, comments apart (a
    comment that shows a command, e.g. `# then: sgmos-tools train ...`, is yielded as its own line)."""
    pending = ""
    for raw in block.split("\n"):
        line = re.sub(r"^\s*[$>] ", "", raw) if not pending else raw
        code, comment = split_comment(line)
        if ENTRY in comment:
            yield comment[comment.index(ENTRY) :]
        if code.rstrip().endswith("\\"):
            pending += code.rstrip()[:-1] + " "
            continue
        yield pending + code
        pending = ""
    if pending:
        yield pending


def tokens(line: str) -> list[str]:
    """Shell words of one line, with &&, |, ; and & as words of their own; unbalanced quotes fall back to spaces."""
    lex = shlex.shlex(line, posix=True, punctuation_chars=";&|")
    lex.whitespace_split = True
    lex.commenters = ""
    try:
        return list(lex)
    except ValueError:
        return line.split()


def commands_in(words: list[str]) -> Iterator[list[str]]:
    """The words after each `sgmos-tools` (or `-m sgmos_tools.cli.main`) that starts a simple command, up to the
    next separator. An `sgmos-tools` elsewhere (`pip install sgmos-tools`) is a package name, not a command."""
    current: list[str] | None = None
    prev: str | None = None
    for word in words:
        if word in SEPARATORS:
            if current is not None:
                yield current
            current = None
        elif current is not None:
            current.append(word)
        else:
            at_start = prev is None or prev in SEPARATORS or prev in WRAPPERS or re.match(r"^\w+=", prev) is not None
            if (at_start and (word == ENTRY or word.endswith("/" + ENTRY))) or (prev == "-m" and word == MODULE_ENTRY):
                current = []
        prev = word
    if current is not None:
        yield current


def shown_commands(text: str, short_forms: Collection[str] = ()) -> list[str]:
    """Every `sgmos-tools ...` command a Markdown text shows, as one line each (fenced blocks and code spans). With
    ``short_forms`` (the command names), a code span such as `segment --model demo` counts as a command too."""
    prose, blocks = split_fences(text)
    lines = [line for block in blocks for line in shell_lines(block)]
    for span in code_spans(prose):
        words = span.removeprefix("$ ").split()
        if span.removeprefix("$ ").startswith(ENTRY):
            lines.append(span.removeprefix("$ "))
        elif words and words[0] in short_forms and any(w.lstrip("[").startswith("-") for w in words[1:]):
            lines.append(f"{ENTRY} {span}")
    found: list[str] = []
    for line in lines:
        found += [shlex.join([ENTRY, *words]) for words in commands_in(tokens(line))]
    return found


def cli_options() -> tuple[dict[str, set[str]], set[str]]:
    """The app's commands with their option names (long, short and --no- forms), and the root's options."""
    from sgmos_tools.cli.main import app

    group: Any = typer.main.get_command(app)  # typer's own click classes, so duck-typed
    help_names = set(group.context_settings.get("help_option_names", ["--help"]))

    def names(cmd: Any) -> set[str]:
        out = set(help_names)
        for p in cmd.params:
            if p.param_type_name == "option":
                out |= set(p.opts) | set(p.secondary_opts)
        return out

    return {name: names(cmd) for name, cmd in group.commands.items()}, names(group)


def check_command(words: list[str], commands: dict[str, set[str]], root: set[str]) -> list[str]:
    """What is wrong with one shown command (the words after `sgmos-tools`): an unknown command or option."""
    command: str | None = None
    problems: list[str] = []
    for raw in words:
        word = raw.strip("[]")  # usage notation: [--save-prob], [--out DIR]
        if word.startswith("-") and len(word) > 1 and not re.match(r"^-\d", word) and word != "--":
            option = word.split("=", 1)[0]
            valid = root if command is None else commands[command] | root
            if option not in valid:
                where = f"`{command}`" if command else "the root command"
                problems.append(f"{option} is not an option of {where}")
        elif command is None:
            if word not in commands:
                return [f"`{word}` is not a command (commands: {', '.join(sorted(commands))})"]
            command = word
    return problems


def check_commands(text: str, commands: dict[str, set[str]], root: set[str]) -> list[str]:
    """One line per shown command of a Markdown text that names an unknown command or option."""
    problems: list[str] = []
    for line in shown_commands(text, short_forms=commands):
        if line in EXEMPT:
            continue
        problems += [f"{line}\n    {p}" for p in check_command(shlex.split(line)[1:], commands, root)]
    return problems


# ---------------------------------------------------------------------------------------------------------------
# Tests


@pytest.fixture(scope="module")
def cli() -> tuple[dict[str, set[str]], set[str]]:
    return cli_options()


def _name(path: Path) -> str:
    return str(path.relative_to(ROOT))


@pytest.mark.parametrize("path", DOCS, ids=_name)
def test_every_relative_link_resolves(path: Path) -> None:
    problems = check_links(path)
    assert not problems, f"{_name(path)}: broken links:\n" + "\n".join(problems)


@pytest.mark.parametrize("path", DOCS, ids=_name)
def test_every_shown_command_is_a_real_command_with_real_options(
    path: Path, cli: tuple[dict[str, set[str]], set[str]]
) -> None:
    problems = check_commands(path.read_text(), *cli)
    assert not problems, f"{_name(path)}: commands the CLI does not have:\n" + "\n".join(problems)


def test_the_docs_show_every_command(cli: tuple[dict[str, set[str]], set[str]]) -> None:
    """Guards the scanner itself: were it to find nothing, the test above would pass on anything."""
    shown = [line for path in DOCS for line in shown_commands(path.read_text(), short_forms=cli[0])]
    named = {shlex.split(line)[1] for line in shown if len(shlex.split(line)) > 1}
    assert len(shown) > 120, len(shown)  # 152 when this test was written
    assert named >= set(cli[0]), f"commands never shown: {set(cli[0]) - named}"


def test_the_command_checker_reports_invented_commands_and_options(
    cli: tuple[dict[str, set[str]], set[str]],
) -> None:
    text = (
        "Run `sgmos-tools segment stores/08 --modle demo`, `sgmos-tools frobnicate stores/08` or `run --geometric`.\n\n"
        "```bash\n"
        "$ sgmos-tools simulate out/sim --frames 20 \\\n"
        "    --sensr hdl64 && sgmos-tools run out/sim --out=o --bogus=1 | tee log   # then: sgmos-tools evalute x\n"
        "torchrun --nproc_per_node 2 -m sgmos_tools.cli.main train s --epoks 2\n"
        "sgmos-tools --verbose info s\n"
        "```\n"
    )
    found = check_commands(text, *cli)
    reasons = "\n".join(problem.split("\n    ", 1)[1] for problem in found)
    for bad in ("--modle", "`frobnicate`", "--sensr", "--bogus", "`evalute`", "--epoks", "--verbose", "--geometric"):
        assert bad in reasons, f"{bad} not reported in:\n{reasons}"
    assert len(found) == 8, reasons  # nothing else: --frames, --out=o and --nproc_per_node (torchrun's) pass


def test_the_command_checker_accepts_real_usage(cli: tuple[dict[str, set[str]], set[str]]) -> None:
    text = (
        "`sgmos-tools --version`, `sgmos-tools -h`, `sgmos-tools variants [--json]`, `sgmos-tools run --help`\n\n"
        "```bash\n"
        "$ sgmos-tools segment stores/08 --model=demo -q [--save-prob] [--out DIR]  # the paper's recipe\n"
        "sgmos-tools simulate out/sim --no-sweep-motion --no-noise; sgmos-tools render s --frames 0:10 --width 512\n"
        'FOO=1 sgmos-tools run "a b" --geo near=15 --geo vote_from=1,5,10 || true\n'
        "sgmos-tools build-map s --min-range -1 --out m.ply  # then: sgmos-tools evaluate-map m.ply --gt s\n"
        'pip install "sgmos-tools[ray]" && pip install sgmos-tools\n'
        "```\n"
    )
    assert check_commands(text, *cli) == []
    assert len(shown_commands(text)) == 10


def test_the_link_checker_reports_missing_files_and_anchors(tmp_path: Path) -> None:
    (tmp_path / "img").mkdir()
    (tmp_path / "img" / "a.png").write_bytes(b"")
    (tmp_path / "other.md").write_text("# Other page\n\n## `build-map`: speed and memory\n\n## Same\n\n## Same\n")
    page = tmp_path / "page.md"
    page.write_text(
        "# Page\n\n![a](img/a.png) [ok](other.md#build-map-speed-and-memory) [dup](other.md#same-1) [self](#page)\n"
        "[web](https://example.org/x) `[not a link](nowhere.md)`\n\n"
        "[gone](missing.md) ![gone](img/b.png) [bad anchor](other.md#nope) [bad self](#nope)\n\n"
        "```\n[in code](nowhere.md)\n```\n"
    )
    problems = "\n".join(check_links(page))
    for bad in ("missing.md", "img/b.png", "other.md#nope", "#nope: no heading with anchor #nope in page.md"):
        assert bad in problems, f"{bad} not reported in:\n{problems}"
    assert "nowhere" not in problems and "a.png" not in problems and "same-1" not in problems
    assert len(problems.splitlines()) == 4


def test_slug_follows_github() -> None:
    assert slug("`preprocess`: raw data -> a sequence store") == "preprocess-raw-data---a-sequence-store"
    assert slug("Logs: streaming read (`benchmarks/bench_logs.py`)") == "logs-streaming-read-benchmarksbench_logspy"
    assert slug("Datasets and fleets: `--executor serial|processes|ray`") == (
        "datasets-and-fleets---executor-serialprocessesray"
    )


def missing_code_names(text: str) -> list[str]:
    """``sgmos_tools.a.b`` names and ``sgmos_tools/a/b.py`` paths in ``text`` that no longer exist in the code."""
    import importlib

    wrong = [p for p in re.findall(r"sgmos_tools/[\w/]+\.py", text) if not (ROOT / p).is_file()]
    for name in sorted(set(re.findall(r"sgmos_tools(?:\.[A-Za-z_]\w*)+", text))):
        parts = name.split(".")
        obj: object = None
        for k in range(len(parts), 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:k]))
            except ImportError:
                continue
            break
        for attr in parts[k:]:
            if not hasattr(obj, attr):
                wrong.append(name)
                break
            obj = getattr(obj, attr)
    return wrong


@pytest.mark.parametrize("path", [*DOCS, ROOT / "tests" / "README.md"], ids=_name)
def test_every_module_and_path_named_exists(path: Path) -> None:
    """After a move of modules, a page that still names the old place fails here, not in a reader's shell."""
    assert missing_code_names(path.read_text()) == []


def test_the_name_checker_reports_old_places() -> None:
    text = "see `sgmos_tools/io/mcap_log.py` and `sgmos_tools.io.logs.mcap.McapScanWriter`, not sgmos_tools.store.Nope"
    assert missing_code_names(text) == ["sgmos_tools/io/mcap_log.py", "sgmos_tools.store.Nope"]
