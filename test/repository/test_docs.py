"""The documents: README.md stays short, every relative link in README.md and docs/*.md leads
to a file that exists (and, for ``file.md#anchor``, to one of its headings, slugged as GitHub
does), and no document points outside the repository (``../shared``).

Links are Markdown inline links and images (``[text](target)``, ``![alt](target)``) and
reference definitions (``[label]: target``) outside fenced code blocks and code spans; URLs
with a scheme (``https:``, ``mailto:``) are not checked. Anchors are the ATX headings
(``#`` ... ``######``) of the target file outside code blocks, and explicit HTML ``id``/``name``
attributes.
"""
from __future__ import annotations

import re
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: GitHub shows a README in full; a newcomer reads this one in five minutes.
README_MAX_BYTES = 10 * 1024
#: What no document may contain: the outside folder the project's first notes lived in.
OUTSIDE = ('../shared', 'shared/thesis', 'REFERENCE_BARS', 'ROS_NOTES')

_FENCE = re.compile(r'^\s{0,3}(`{3,}|~{3,})')
_CODE_SPAN = re.compile(r'(`+)(?:.+?)\1')
_INLINE_LINK = re.compile(r'!?\[[^\]]*\]\(\s*(<[^>]*>|[^)\s]+)(?:\s+(?:"[^"]*"|\'[^\']*\'))?\s*\)')
_REFERENCE = re.compile(r'^\s{0,3}\[[^\]]+\]:\s*(<[^>]*>|\S+)')
_HEADING = re.compile(r'^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$')
_HTML_ID = re.compile(r'<a\s[^>]*(?:id|name)\s*=\s*"([^"]+)"', re.IGNORECASE)
_SCHEME = re.compile(r'^[A-Za-z][A-Za-z0-9+.-]*:')


def documents() -> list[Path]:
    """README.md and every Markdown file directly in docs/."""
    return [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]


def prose_lines(text: str) -> list[tuple[int, str]]:
    """(line number, line) of the lines outside fenced code blocks."""
    lines, fence = [], None
    for number, line in enumerate(text.splitlines(), 1):
        match = _FENCE.match(line)
        if fence is None and match:
            fence = match.group(1)[0]
        elif fence is not None and match and match.group(1)[0] == fence:
            fence = None
        elif fence is None:
            lines.append((number, line))
    return lines


def links(text: str) -> list[tuple[int, str]]:
    """(line number, target) of every link and image outside code."""
    found = []
    for number, line in prose_lines(text):
        line = _CODE_SPAN.sub('', line)
        found += [(number, m.group(1).strip('<>')) for m in _INLINE_LINK.finditer(line)]
        found += [(number, m.group(1).strip('<>')) for m in _REFERENCE.finditer(line)]
    return found


def github_slug(heading: str) -> str:
    """The anchor GitHub gives a heading: its text without markup, lower case, every character
    but letters, digits, marks, ``_``, ``-`` and spaces dropped, spaces made ``-``."""
    text = re.sub(r'!?\[([^\]]*)\]\([^)]*\)', r'\1', heading)  # links and images: their text
    text = re.sub(r'<[^>]+>', '', text)  # inline HTML
    text = text.replace('`', '').replace('*', '')
    text = re.sub(r'(?<!\w)_+|_+(?!\w)', '', text)  # emphasis underscores, not snake_case
    kept = ''.join(c for c in text.lower()
                   if c in '-_ ' or unicodedata.category(c)[0] in 'LNM')
    return kept.replace(' ', '-')


def anchors(text: str) -> set[str]:
    """Every anchor of a Markdown document: its headings' slugs (a repeated one gets -1, -2,
    ... as on GitHub) and explicit HTML ids."""
    found, seen = set(), {}
    for _, line in prose_lines(text):
        match = _HEADING.match(line)
        if match:
            slug = github_slug(match.group(2))
            count = seen.get(slug, 0)
            seen[slug] = count + 1
            found.add(slug if count == 0 else f'{slug}-{count}')
        found.update(_HTML_ID.findall(line))
    return found


def broken_links(doc: Path, root: Path = ROOT) -> list[str]:
    """What is wrong with each relative link of ``doc``, one line each ('' when all are fine)."""
    problems = []
    for number, target in links(doc.read_text(encoding='utf-8')):
        if _SCHEME.match(target) or target.startswith('//'):
            continue
        path_part, _, anchor = target.partition('#')
        where = f'{doc.relative_to(root)}:{number}: {target}'
        dest = (doc.parent / path_part).resolve() if path_part else doc.resolve()
        if root.resolve() not in (dest, *dest.parents):
            problems.append(f'{where}: outside the repository')
        elif not dest.exists():
            problems.append(f'{where}: no such file')
        elif anchor and dest.suffix == '.md' and anchor not in anchors(
                dest.read_text(encoding='utf-8')):
            problems.append(f'{where}: no heading #{anchor} in {dest.relative_to(root.resolve())}')
    return problems


def test_the_readme_is_at_most_10_kb():
    size = (ROOT / 'README.md').stat().st_size
    assert size <= README_MAX_BYTES, f'README.md is {size} bytes, at most {README_MAX_BYTES}'


@pytest.mark.parametrize('doc', documents(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(doc):
    problems = broken_links(doc)
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('doc', [*documents(), *sorted((ROOT / 'config').rglob('*.yaml'))],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_no_document_points_outside_the_repository(doc):
    text = doc.read_text(encoding='utf-8')
    found = [word for word in OUTSIDE if word in text]
    assert not found, f'{doc.relative_to(ROOT)} mentions {found}: state the fact and its ' \
                      f'original source in docs/references.md instead'


def test_the_readme_links_into_every_document():
    readme = {target.partition('#')[0] for _, target in links(
        (ROOT / 'README.md').read_text(encoding='utf-8'))}
    names = {f'docs/{doc.name}' for doc in documents()[1:]} | {'docs/mission.md'}
    assert not names - readme, sorted(names - readme)


# The checks themselves, on documents made for the purpose: each can fail.

@pytest.mark.parametrize('heading, slug', [
    ('The `quad` command', 'the-quad-command'),
    ('Real time (`quad fly --realtime`)', 'real-time-quad-fly---realtime'),
    ('Reliability: faults, fuzzing, durability', 'reliability-faults-fuzzing-durability'),
    ('Repairs in flight (issues 5, 7 and 8)', 'repairs-in-flight-issues-5-7-and-8'),
    ('`max_estimate_age_s` and *overload*', 'max_estimate_age_s-and-overload'),
    ('A [linked](x.md) heading', 'a-linked-heading'),
])
def test_slugs_are_githubs(heading, slug):
    assert github_slug(heading) == slug


def test_anchors_number_repeated_headings_and_skip_code():
    text = '# Top\n## Part\n## Part\n```\n# not a heading\n```\n<a id="here"></a>\n'
    assert anchors(text) == {'top', 'part', 'part-1', 'here'}


def test_links_in_code_are_not_links():
    text = 'See [a](a.md) and `[b](b.md)`.\n```\n[c](c.md)\n```\n![d](img/d.png "D")\n[e]: e.md\n'
    assert [target for _, target in links(text)] == ['a.md', 'img/d.png', 'e.md']


def test_a_broken_link_a_missing_anchor_and_an_outside_path_are_found(tmp_path):
    (tmp_path / 'docs').mkdir()
    (tmp_path / 'docs' / 'other.md').write_text('# Other\n## Known part\n', encoding='utf-8')
    doc = tmp_path / 'README.md'
    doc.write_text('[ok](docs/other.md#known-part) [gone](docs/gone.md) '
                   '[anchor](docs/other.md#unknown) [self](#nothing) [up](../x.md) '
                   '[web](https://example.com/a.md)\n', encoding='utf-8')
    problems = broken_links(doc, root=tmp_path)
    assert [p.split(': ', 1)[1] for p in problems] == [
        'docs/gone.md: no such file',
        'docs/other.md#unknown: no heading #unknown in docs/other.md',
        '#nothing: no heading #nothing in README.md',
        '../x.md: outside the repository',
    ]
