"""docs/parameters.md is what the parameter specs render to; README and docs links resolve."""

from pathlib import Path
import re

import pytest

from vspeed_ros.cli import param_docs
from vspeed_ros.core.pipeline.params import PARAMS, ParamSpec
from vspeed_ros.ros import blob_node, flow_node, intake_node, pipeline, speed_node

REPO_ROOT = Path(__file__).resolve().parents[1]
PAGES = [REPO_ROOT / 'README.md', *sorted((REPO_ROOT / 'docs').glob('*.md'))]
# [text](target) and ![alt](target); the target ends at whitespace or ')'.
_LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)(?:\s+"[^"]*")?\)')
_FENCE = re.compile(r'^```.*?^```', re.MULTILINE | re.DOTALL)


def test_parameters_page_is_generated_from_the_code():
    page = REPO_ROOT / param_docs.DOCS_PATH
    assert page.read_text(encoding='utf-8') == param_docs.render_parameter_docs(), (
        f'{param_docs.DOCS_PATH} differs from the parameter specs: run '
        f'`{param_docs.COMMAND}` from the repository root and commit the page')


def test_check_mode_reports_a_stale_page(tmp_path, capsys):
    stale = tmp_path / 'parameters.md'
    text = param_docs.render_parameter_docs()
    stale.write_text(text.replace('`0.09`', '`0.08`', 1), encoding='utf-8')
    assert param_docs.main(['--check', '-o', str(stale)]) == 1
    captured = capsys.readouterr()
    assert '-| `tracking.point_height_footprints` | float | `0.08`' in captured.out
    assert param_docs.COMMAND in captured.err
    assert param_docs.main(['-o', str(stale)]) == 0
    assert param_docs.main(['--check', '-o', str(stale)]) == 0
    assert stale.read_text(encoding='utf-8') == text


def test_every_declared_parameter_has_one_row_under_its_node():
    text = param_docs.render_parameter_docs()
    sections = dict(re.findall(r'^## (\S+.*?)\n(.*?)(?=^## |\Z)', text,
                               re.MULTILINE | re.DOTALL))
    for node, specs in (('intake_node', intake_node.ALL_SPECS),
                        ('flow_node', flow_node.ALL_SPECS),
                        ('blob_node', blob_node.ALL_SPECS),
                        ('speed_node', speed_node.ALL_SPECS)):
        for spec in specs:
            row = param_docs.spec_row(spec)
            shared = sections['Declared by several nodes']
            assert row in sections[node] or (row[:-1] in shared and node in shared), spec.name
    # Every spec the pipeline declares is on the page, the core schema included.
    for spec in set(pipeline.ALL_SPECS) | set(PARAMS):
        assert f'| `{spec.name}` | {spec.kind} |' in text, spec.name


def test_row_formats_a_range_choices_and_an_array():
    assert param_docs.spec_row(ParamSpec('a.b', 3, 'x | y', min=1, max=2 ** 31 - 1,
                                         read_only=True)) == \
        '| `a.b` | int | `3` | [1, 2147483647] | yes | x \\| y |'
    assert param_docs.spec_row(ParamSpec('a.c', 'm', 'd', choices=('m', 'n'))) == \
        "| `a.c` | str | `'m'` | m, n |  | d |"
    assert param_docs.spec_row(ParamSpec('a.d', (), 'e', min=-1e-3)) == \
        '| `a.d` | float_array | `[]` | [-0.001, inf] |  | e |'


def _slug(heading: str) -> str:
    """Return the anchor GitHub gives a Markdown heading."""
    text = heading.strip().lower()
    text = re.sub(r'[^\w\- ]', '', text)
    return text.replace(' ', '-')


def _anchors(page: Path) -> set[str]:
    text = _FENCE.sub('', page.read_text(encoding='utf-8'))
    return {_slug(m) for m in re.findall(r'^#+\s+(.*)$', text, re.MULTILINE)}


def _links(page: Path) -> list[str]:
    return _LINK.findall(_FENCE.sub('', page.read_text(encoding='utf-8')))


@pytest.mark.parametrize('page', PAGES, ids=[str(p.relative_to(REPO_ROOT)) for p in PAGES])
def test_relative_links_resolve(page):
    bad = []
    for target in _links(page):
        if re.match(r'[a-z][a-z0-9+.-]*:', target):
            continue  # http:, https:, mailto:, ws:
        path, _, anchor = target.partition('#')
        resolved = (page.parent / path).resolve() if path else page
        if not resolved.exists():
            bad.append(f'{target}: no such file')
        elif anchor and resolved.suffix == '.md' and anchor not in _anchors(resolved):
            bad.append(f'{target}: no heading #{anchor} in {resolved.name}')
    assert not bad, f'{page.relative_to(REPO_ROOT)}: ' + '; '.join(bad)


def test_readme_is_short_and_leads_to_every_docs_page():
    readme = REPO_ROOT / 'README.md'
    lines = readme.read_text(encoding='utf-8').splitlines()
    assert len(lines) < 300, f'README.md has {len(lines)} lines: move detail to docs/'
    text = '\n'.join(lines)
    for command in ('make demo', 'make test'):
        assert f'    {command}' in text, command
    linked = {(readme.parent / t.partition('#')[0]).resolve() for t in _links(readme)}
    missing = [p.name for p in PAGES[1:] if p.resolve() not in linked]
    assert not missing, f'docs pages the README does not link: {missing}'
