"""The measured tables of README.md and docs/*.md, written from the committed run files.

A generated table sits between two markers that say how to make it:

    <!-- pst-docs: summary docs/runs/pusht-mlp-default -->
    | space | seeds | ... |
    <!-- /pst-docs -->

`update_text` rewrites every such block from the run files (`python scripts/docs_tables.py`,
`make docs`), and tests/eval/test_docs.py fails where a committed block differs from what
the run files give. The kinds (`KINDS`), each over the run directories or results.json files
named (paths relative to the repository root):

- `summary PATH...`: the summary table of the one experiment the paths hold;
- `real-world PATH...`: the paper's real-world metrics of that experiment;
- `claims PATH...`: the claims' verdicts over every experiment (`pst report`'s first table);
- `comparisons PATH... keys=K1,K2`: those claims' comparisons, with their intervals;
- `halved PATH...`: the verdicts that change when every δ is halved;
- `rule`: the verdict rule (`pst.eval.claims.REGIONS`).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from pst.eval.claims import check_claims, rule_text
from pst.eval.experiments import Experiment, load_experiments
from pst.eval.records import summary
from pst.eval.report import claims_markdown, real_world_markdown, summary_markdown

BLOCK = re.compile(r"(<!-- pst-docs: (?P<spec>[^\n]*?) -->\n)(?P<body>.*?)(<!-- /pst-docs -->)", re.S)


class Sources:
    """The experiments of each set of paths, read once per set (relative to `root`)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._cache: dict[tuple[str, ...], list[Experiment]] = {}

    def experiments(self, paths: list[str]) -> list[Experiment]:
        key = tuple(paths)
        if key not in self._cache:
            if not paths:
                raise ValueError("pst-docs: name the run directories or results.json files the table is made from")
            self._cache[key] = load_experiments([self.root / p for p in paths])
        return self._cache[key]

    def one(self, paths: list[str]) -> Experiment:
        found = self.experiments(paths)
        if len(found) != 1:
            raise ValueError(f"pst-docs: {' '.join(paths)} hold {len(found)} experiments; a table shows one")
        return found[0]


def _comparisons(sources: Sources, args: list[str]) -> str:
    keys = next((a.removeprefix("keys=").split(",") for a in args if a.startswith("keys=")), None)
    paths = [a for a in args if not a.startswith("keys=")]
    claims = [c for c in check_claims(sources.experiments(paths)) if keys is None or c.key in keys]
    if keys is not None and {c.key for c in claims} != set(keys):
        raise ValueError(f"pst-docs: keys {keys}: no such claim among {[c.key for c in check_claims([])]}")
    text = claims_markdown(claims)
    return text[text.index("| claim | where") : text.index("\n\nAt half")]


def _claims(sources: Sources, args: list[str]) -> str:
    text = claims_markdown(check_claims(sources.experiments(args)))
    return text[: text.index("\n\n")]


def _halved(sources: Sources, args: list[str]) -> str:
    text = claims_markdown(check_claims(sources.experiments(args)))
    return text[text.index("At half") :]


KINDS: dict[str, Callable[[Sources, list[str]], str]] = {
    "summary": lambda s, a: summary_markdown(summary(s.one(a).records)),
    "real-world": lambda s, a: real_world_markdown(s.one(a).records),
    "claims": _claims,
    "comparisons": _comparisons,
    "halved": _halved,
    "rule": lambda s, a: rule_text(),
}


def render(spec: str, sources: Sources) -> str:
    """The table a block's `spec` (`KIND ARGS...`) names, from the run files."""
    kind, *args = spec.split()
    if kind not in KINDS:
        raise ValueError(f"pst-docs: unknown kind {kind!r}; expected one of {', '.join(KINDS)}")
    return KINDS[kind](sources, args)


def update_text(text: str, sources: Sources) -> str:
    """`text` with every generated block rewritten."""
    return BLOCK.sub(lambda m: m.group(1) + render(m.group("spec"), sources) + "\n" + m.group(4), text)


def stale_blocks(text: str, sources: Sources) -> list[str]:
    """The specs of the blocks of `text` that differ from what the run files give."""
    return [m.group("spec") for m in BLOCK.finditer(text) if m.group("body") != render(m.group("spec"), sources) + "\n"]
