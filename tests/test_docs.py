"""The docs are what their data and the code say: generated blocks, code blocks, commands."""

import re
import shlex
import tomllib
from pathlib import Path

import pytest

from benchmarks import render_docs

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _fenced(path, lang):
    return re.findall(rf"```{lang}\n(.*?)```", path.read_text(), re.S)


def test_every_generated_block_and_value_is_what_the_committed_data_give():
    stale = [str(p.relative_to(ROOT)) for p, _ in render_docs.differing()]
    assert not stale, f"run python -m benchmarks.render_docs: {stale}"


def test_the_renderer_refuses_a_marker_without_data(tmp_path):
    with pytest.raises(render_docs.DataError, match="no committed run"):
        render_docs.render_text("<!-- v no_such_run riccati.norm_P .3g -->?<!-- /v -->")
    with pytest.raises(render_docs.DataError, match="unknown generated block"):
        render_docs.render_text("<!-- generated: nothing -->\n<!-- end: nothing -->")


@pytest.mark.parametrize("path", [p for p in DOCS if _fenced(p, "python")],
                         ids=lambda p: p.name)
def test_python_blocks_run(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for block in _fenced(path, "python"):
        exec(compile(block, str(path), "exec"), {"__name__": "__doc_block__"})


def test_the_studies_shown_are_the_bundled_ones():
    """The first study shown is r_sweep.toml whole; every other one is a table of a bundled
    study file, as it is there."""
    first, *parts = _fenced(ROOT / "docs" / "studies.md", "toml")
    folder = ROOT / "scenarios" / "files" / "studies"
    assert tomllib.loads(first) == tomllib.loads((folder / "r_sweep.toml").read_text())
    bundled = [tomllib.loads(f.read_text()) for f in sorted(folder.glob("*.toml"))]
    for part in parts:
        shown = tomllib.loads(part)
        assert any(all(b.get(k) == v for k, v in shown.items()) for b in bundled), part


def _commands():
    for p in DOCS:
        for line in p.read_text().splitlines():
            line = line.strip()
            if line.startswith("patternbench ") or " && patternbench " in line:
                cmd = re.split(r"\s#\s", line[line.index("patternbench "):])[0]
                yield p.name, cmd.split(" && ")[0].split(" | ")[0]


@pytest.mark.parametrize("where, cmd", list(_commands()))
def test_every_command_shown_parses(where, cmd):
    """Each `patternbench ...` line of the docs is a valid command line of the CLI."""
    from scenarios.cli import build_parser
    args = shlex.split(cmd)[1:]
    try:
        build_parser().parse_args(args)
    except SystemExit as exc:
        pytest.fail(f"{where}: {cmd!r} does not parse (exit {exc.code})")


def test_the_sentence_counter_counts_a_known_text():
    """The readability check on a text whose sentences are counted by hand: a heading, a
    table, code and a comment are not prose; a list item is a sentence of its own."""
    from benchmarks import readability
    text = ("# A heading\n\nOne two three. Four five, e.g. six seven.\n\n| a | b |\n|---|---|\n\n"
            "    code line here\n\n- an item of five words\n- two `code span` items.\n"
            "<!-- a comment -->\nLast <!-- v run x.y .3g -->1.5<!-- /v --> one.\n")
    units = readability.prose_units(text)
    counts = [len(readability.words(s)) for u in units for s in readability.sentences(u)]
    assert counts == [3, 5, 5, 3, 3]


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_sentences_are_short(path):
    """README.md and the docs pages: at most 22 words per sentence on average, none over 50
    (``python -m benchmarks.readability --long`` lists the long ones)."""
    from benchmarks import readability
    n, mean, longest, over, text = readability.page_stats(path)
    assert mean <= readability.MEAN_LIMIT, (path.name, mean)
    assert over == 0, (path.name, longest, text[:200])


def test_a_default_quoted_in_prose_is_the_code_s():
    """A ``code:`` marker renders the default the code uses, so an edit of either is caught."""
    from lmi.ladder import LadderSettings
    from ocp.settings import DEFAULTS
    text = ("<!-- v code:lmi.ladder.LadderSettings chain_links d -->0<!-- /v --> and "
            "<!-- v code:ocp.settings.DEFAULTS memory_fraction .2g% -->0<!-- /v -->")
    out = render_docs.render_text(text)
    assert f"-->{LadderSettings().chain_links}<!--" in out
    assert f"-->{100 * DEFAULTS.memory_fraction:.2g} %<!--" in out
    with pytest.raises(render_docs.DataError, match="no code default"):
        render_docs.render_text("<!-- v code:ocp.settings.NO_SUCH - d -->0<!-- /v -->")
