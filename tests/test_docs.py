"""The README and docs/ say only what exists: every relative link resolves (a file, and a
heading for an anchor), every `gcs` subcommand and flag they show is in `gcs ... --help`,
and the README stays short."""

from __future__ import annotations

import re
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)


def slug(heading: str) -> str:
    """GitHub's anchor for a heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text())
    return {slug(m.group(1)) for m in re.finditer(r"^#+\s+(.*)$", text, re.M)}


def test_the_readme_is_at_most_250_lines():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    bad = []
    for target in LINK.findall(FENCE.sub("", page.read_text())):
        if re.match(r"^[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        dest = page if not path else (page.parent / path).resolve()
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"{target}: no heading #{anchor}")
    assert not bad, bad


@cache
def help_text(*words: str) -> str:
    proc = subprocess.run([sys.executable, "-m", "gcs.cli", *words, "--help"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, f"gcs {' '.join(words)} --help: {proc.stderr[-300:]}"
    return proc.stdout


def shown_commands(page: Path) -> list[list[str]]:
    """The `gcs ...` command lines in the page's code blocks and inline code."""
    text = page.read_text()
    spans = [b for b in FENCE.findall(text)]
    spans += re.findall(r"`([^`\n]+)`", FENCE.sub("", text))
    out = []
    for span in spans:
        for line in span.splitlines():
            line = line.strip().removeprefix("$ ")
            m = re.match(r"^(?:\.venv/bin/)?gcs\s+([a-z].*)$", line)
            if m:
                out.append(m.group(1).split("#")[0].split())
    return out


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_gcs_command_and_flag_shown_exists(page):
    subcommands = re.search(r"\{([a-z,]+)\}", help_text()).group(1).split(",")
    bad = []
    for words in shown_commands(page):
        sub = words[0]
        if sub not in subcommands:
            bad.append(f"gcs {' '.join(words)}: no subcommand {sub!r}")
            continue
        words_help = [sub]
        nested = re.search(r"\{([a-z,-]+)\}", help_text(sub))
        if nested and len(words) > 1 and words[1] in nested.group(1).split(","):
            words_help.append(words[1])
        text = help_text(*words_help)
        for flag in (w.strip("[](),").split("=")[0] for w in words
                     if w.strip("[](),").startswith("--")):
            if flag not in text:
                bad.append(f"gcs {' '.join(words)}: {flag} is not in "
                           f"`gcs {' '.join(words_help)} --help`")
    assert not bad, bad
