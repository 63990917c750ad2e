"""The executed notebooks as a book: HTML copies that open offline and an index that links
every notebook, its run time and the report; a headless Chromium follows every link."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from urllib.parse import urljoin

import nbformat
import pytest
from support.browser import dump_dom, find_chromium

from rposelib.experiments.book import MATHJAX_DIR, notebook_outline, write_index
from rposelib.experiments.notebooks import NOTEBOOK_DIR, execute_notebooks

pytestmark = pytest.mark.slow

_HREF = re.compile(r'<a\b[^>]*\bhref="([^"#]+)"')
_REMOTE = re.compile(r'<(?:script|link)\b[^>]*\b(?:src|href)="(https?://[^"]+)"')


def _notebook(path: Path, title: str, code: str = "print(6 * 7)") -> None:
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell(
            f"# {title}\n\n**What you will learn**\n\n* the pinhole model, $u = f x / z + c$;\n"
            "* a second idea\n  on two lines.\n\n**Paper:** none."
        ),
        nbformat.v4.new_code_cell(code),
    ]
    nbformat.write(nb, path)


@pytest.fixture(scope="module")
def book(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("book")
    nbs = root / "nbs"
    nbs.mkdir()
    _notebook(nbs / "00_first.ipynb", "00 · First")
    # the bar's closing newline reaches the kernel after the print: a blank stderr output
    bar = "import time\nfrom tqdm import tqdm\nfor _ in tqdm(range(5), mininterval=0):\n"
    bar += "    time.sleep(0.05)\nprint(42)"
    _notebook(nbs / "01_second.ipynb", "01 · Second", bar)
    (root / "report").mkdir()
    (root / "report" / "report.md").write_text("# Report\n\n| a | b |\n|---|---|\n| 1 | 2 |\n")
    res = execute_notebooks(root / "notebooks", smoke=True, notebook_dir=nbs, timeout=120)
    assert [r[0] for r in res] == ["00_first.ipynb", "01_second.ipynb"], res
    assert all(r[2] == "ok" for r in res), res
    return root / "notebooks"


def test_outline_reads_title_and_what_you_learn(tmp_path) -> None:
    _notebook(tmp_path / "03_x.ipynb", "03 · X")
    title, learn = notebook_outline(tmp_path / "03_x.ipynb")
    assert title == "03 · X"
    assert learn == "the pinhole model, $u = f x / z + c$; a second idea on two lines"


def test_every_committed_notebook_has_an_outline() -> None:
    for path in sorted(NOTEBOOK_DIR.glob("*.ipynb")):
        title, learn = notebook_outline(path)
        assert title[:2] == path.name[:2], (path.name, title)
        assert learn, f"{path.name}: no 'What you will learn' list"


def test_index_lists_every_notebook_with_time_and_the_report(book: Path) -> None:
    index = (book / "index.html").read_text()
    runs = json.loads((book / "runs.json").read_text())
    assert set(runs) == {"00_first.ipynb", "01_second.ipynb"}
    assert all(r["mode"] == "smoke" and r["status"] == "ok" for r in runs.values())
    links = _HREF.findall(index)
    assert links == [
        "report.html",
        "00_first.html",
        "00_first.ipynb",
        "01_second.html",
        "01_second.ipynb",
    ], links
    for r in runs.values():
        assert f"{r['seconds']:.0f} s (smoke)" in index
    assert "<td>2</td>" in (book / "report.html").read_text()


def test_a_progress_bar_is_kept_as_one_text_line(book: Path) -> None:
    nb = nbformat.read(book / "01_second.ipynb", as_version=4)
    bars = [o for o in nb.cells[1].outputs if o.get("name") == "stderr" and "5/5" in o.text]
    assert len(bars) == 1 and "\r" not in bars[0].text and "0/5" not in bars[0].text, bars
    blank = [o for o in nb.cells[1].outputs if o.output_type == "stream" and not o.text.strip()]
    assert blank == [], nb.cells[1].outputs


def test_pages_need_no_network(book: Path) -> None:
    assert (book / MATHJAX_DIR / "MathJax.js").exists()
    for page in ("index.html", "report.html", "00_first.html", "01_second.html"):
        text = (book / page).read_text()
        assert _REMOTE.findall(text) == [], (page, _REMOTE.findall(text))
    assert f'src="{MATHJAX_DIR}/MathJax.js' in (book / "00_first.html").read_text()


def test_a_notebook_not_yet_run_is_listed_without_a_link(book: Path, tmp_path) -> None:
    nbs = tmp_path / "nbs"
    nbs.mkdir()
    _notebook(nbs / "00_first.ipynb", "00 · First")
    _notebook(nbs / "09_later.ipynb", "09 · Later")
    copy = shutil.copytree(book, tmp_path / "book", ignore=shutil.ignore_patterns(MATHJAX_DIR))
    index = write_index(copy, nbs).read_text()
    assert "09 · Later <small>(not executed yet)</small>" in index
    assert "09_later.html" not in index and "report.html" not in index
    assert '<a href="00_first.html">' in index


def test_chromium_follows_every_link_offline(book: Path) -> None:
    chromium = find_chromium()
    if chromium is None:
        pytest.skip("chromium is not installed (scripts/install_chromium.sh installs it)")
    start = (book / "index.html").as_uri()
    dom = dump_dom(start, chromium)
    assert "rposelib: the notebooks" in dom
    links = _HREF.findall(dom)
    assert len(links) == 5, links
    for link in links:
        url = urljoin(start, link)
        target = Path(url.removeprefix("file://"))
        assert target.is_file(), f"the index links {link}, which does not exist"
        if link.endswith(".ipynb"):
            assert nbformat.read(target, as_version=4).cells
            continue
        page = dump_dom(url, chromium, virtual_time_ms=15000)
        if link == "report.html":
            assert "<td>2</td>" in page
            continue
        assert "42" in page  # the executed output
        # MathJax, read from the book's own copy, typeset the formula
        assert "MathJax" in page and 'class="MathJax' in page, link


def test_a_cell_that_times_out_is_run_once_more_then_reported(tmp_path, capsys) -> None:
    nbs = tmp_path / "nbs"
    nbs.mkdir()
    _notebook(nbs / "00_slow.ipynb", "00 · Slow", "import time\ntime.sleep(30)")
    (res,) = execute_notebooks(tmp_path / "book", smoke=True, notebook_dir=nbs, timeout=2)
    assert res[0] == "00_slow.ipynb" and res[2].startswith("CellTimeoutError"), res
    assert "00_slow.ipynb: CellTimeoutError" in capsys.readouterr().out  # the second try
    assert "CellTimeoutError" in (tmp_path / "book" / "index.html").read_text()
