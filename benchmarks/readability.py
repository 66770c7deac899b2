"""Words per sentence on each page of README.md and docs/*.md.

    python -m benchmarks.readability            # the table: page, sentences, mean, longest, over 50

What counts as prose: headings, tables, code (fenced, indented and inline) and HTML comments
are removed; a generated value (``<!-- v ... -->`` ... ``<!-- /v -->``) counts as one word;
each list item is a unit of its own, as is each paragraph. A unit is cut into sentences at
a full stop, question or exclamation mark followed by a space and a capital, digit or
opening mark. A list item without a full stop is one sentence. A word is a run of
non-space characters with a letter or digit in it; an inline code span is one word.
"""

import argparse
import re
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: The limits a page is held to.
MEAN_LIMIT = 22
LONGEST_LIMIT = 50

_VALUE = re.compile(r"<!-- v \S+ \S+ \S+ -->(.*?)<!-- /v -->", re.S)
_COMMENT = re.compile(r"<!--.*?-->", re.S)
_CODE_SPAN = re.compile(r"`[^`\n]+`")
_LINK = re.compile(r"\[([^\]]+)\]\([^)]+\)")
_ITEM = re.compile(r"^\s*(?:[-*+]|\d+[.)])\s+")
# abbreviations after which a full stop does not end a sentence
_ABBREV = ("e.g.", "i.e.", "cf.", "vs.", "Fig.", "Figs.", "Eq.", "eq.", "Eqs.", "eqs.",
           "et al.", "Sec.", "Thm.", "resp.", "approx.", "No.", "Alg.")
_END = re.compile(r"(?<=[.!?])[)\]\"']*\s+(?=[A-Z0-9(\"'*_`|χΧ∞≤≥−±])")


def prose_units(text):
    """The page's paragraphs and list items, as strings of running text."""
    text = _VALUE.sub(lambda m: "V" if m.group(1).strip() else "", text)
    text = _COMMENT.sub("", text)
    units, current, fenced = [], [], False
    prev_blank = True

    def close():
        if current:
            units.append(" ".join(current))
            current.clear()

    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("```"):
            fenced = not fenced
            close()
            continue
        if fenced:
            continue
        if not stripped:
            close()
            prev_blank = True
            continue
        if stripped.startswith("#") or stripped.startswith("|"):
            close()
            prev_blank = False
            continue
        # an indented block after a blank line, not inside a list item, is code
        if line.startswith("    ") and prev_blank and not current:
            prev_blank = True
            continue
        if _ITEM.match(line):
            close()
        current.append(stripped)
        prev_blank = False
    close()
    return units


def sentences(unit):
    """The sentences of one paragraph or list item."""
    item = bool(_ITEM.match(unit))
    unit = _ITEM.sub("", unit, count=1)
    unit = _CODE_SPAN.sub("C", unit)
    unit = _LINK.sub(r"\1", unit)
    for abbr in _ABBREV:
        unit = unit.replace(abbr + " ", abbr.replace(".", "\0") + " ")
    parts = [p.replace("\0", ".") for p in _END.split(unit)]
    out = [p for p in parts if words(p)]
    return out if out or not item else []


def words(sentence):
    return [w for w in sentence.split() if re.search(r"[A-Za-z0-9\u0370-\u03ff]", w)]


def page_stats(path):
    """(sentences, mean words, longest, over the limit, the longest sentence) of a page."""
    lengths, longest_text = [], ""
    for unit in prose_units(Path(path).read_text()):
        for s in sentences(unit):
            n = len(words(s))
            lengths.append(n)
            if n >= max(lengths):
                longest_text = s
    if not lengths:
        return 0, 0.0, 0, 0, ""
    return (len(lengths), statistics.fmean(lengths), max(lengths),
            sum(n > LONGEST_LIMIT for n in lengths), longest_text)


def long_sentences(path, limit=LONGEST_LIMIT):
    """Every sentence of a page over ``limit`` words."""
    return [s for unit in prose_units(Path(path).read_text()) for s in sentences(unit)
            if len(words(s)) > limit]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--long", action="store_true", help="print the sentences over the limit")
    args = ap.parse_args(argv)
    print("| page | sentences | mean words per sentence | longest | over 50 |")
    print("|---|---|---|---|---|")
    for p in PAGES:
        n, mean, longest, over, _ = page_stats(p)
        print(f"| {p.relative_to(ROOT)} | {n} | {mean:.0f} | {longest} | {over} |")
        if args.long:
            for s in long_sentences(p):
                print(f"    [{len(words(s))}] {s}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
