"""data/README.md lists every committed data file with the sha256 of the committed bytes."""

from __future__ import annotations

import hashlib
import re

from rposelib.config import REPO_ROOT
from rposelib.datasets.shards import TINY_DATASETS

DATA = REPO_ROOT / "data"
README = DATA / "README.md"
# a table row whose first cell is a path in backticks and whose last cell is a sha256
ROW = re.compile(r"^\|\s*`(?P<path>[^`]+)`\s*\|(?:.*\|)?\s*`(?P<sha>[0-9a-f]{64})`\s*\|\s*$")


def manifest() -> dict[str, list[str]]:
    rows: dict[str, list[str]] = {}
    for line in README.read_text().splitlines():
        m = ROW.match(line)
        if m:
            rows.setdefault(m["path"], []).append(m["sha"])
    return rows


def test_every_data_file_is_listed_once_with_its_sha256():
    rows = manifest()
    # the tiny sets are generated from data/synth/tiny.json, not committed (.gitignore)
    made = tuple(f"synth/{name}/" for name in TINY_DATASETS)
    files = sorted(
        f
        for f in (p.relative_to(DATA).as_posix() for p in DATA.rglob("*"))
        if (DATA / f).is_file()
        and not f.endswith(".md")
        and not f.startswith(made)
        and not f.startswith("synth/.")
    )
    assert files, f"no data files under {DATA}"
    missing = [f for f in files if f not in rows]
    assert not missing, f"{README} has no sha256 row for {missing}"
    twice = {f: shas for f, shas in rows.items() if len(shas) > 1}
    assert not twice, f"{README} lists these more than once: {twice}"
    stale = [f for f in rows if f not in files]
    assert not stale, f"{README} lists files that are not in {DATA}: {stale}"
    actual = {f: hashlib.sha256((DATA / f).read_bytes()).hexdigest() for f in files}
    wrong = {f: (rows[f][0][:12], sha[:12]) for f, sha in actual.items() if sha != rows[f][0]}
    assert not wrong, f"sha256 in {README} (listed, actual) differs for {wrong}"
