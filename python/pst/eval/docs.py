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
- `claims PATH... at=SET`: the claims' verdicts over every experiment in the verdict set SET
  (`paper`: the paper's claims at the paper's settings; `pst`, the default: pst's extension;
  `pst report`'s first table of each set);
- `comparisons PATH... keys=K1,K2 at=SET`: those claims' comparisons, with their intervals;
- `halved PATH... at=SET`: the verdicts that change when every δ is halved;
- `holm PATH... at=SET`: the claims whose verdict changes under Holm's adjustment;
- `differences PATH...`: the claims whose verdict differs between the two sets;
- `rule`: the verdict rule (`pst.eval.verdicts.REGIONS`).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from pst.eval.claims import VERDICT_SETS, Claim, check_claims
from pst.eval.claims_tables import check_every_set, claims_markdown, halved_markdown, holm_markdown, set_differences
from pst.eval.experiments import Experiment, load_experiments
from pst.eval.records import summary
from pst.eval.report import real_world_markdown, summary_markdown
from pst.eval.verdicts import rule_text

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


def _options(args: list[str]) -> tuple[list[str], dict[str, str]]:
    """A block's paths and its `name=value` options."""
    options = dict(a.split("=", 1) for a in args if "=" in a)
    return [a for a in args if "=" not in a], options


def _claims_of(sources: Sources, args: list[str]) -> tuple[list[Claim], dict[str, str]]:
    """The claims of the paths of `args` in the verdict set its `at=` names (default `pst`)."""
    paths, options = _options(args)
    sets = {s.key: s for s in VERDICT_SETS}
    at = options.get("at", "pst")
    if at not in sets:
        raise ValueError(f"pst-docs: at={at}: expected one of {', '.join(sets)}")
    return check_claims(sources.experiments(paths), sets[at]), options


def _comparisons(sources: Sources, args: list[str]) -> str:
    claims, options = _claims_of(sources, args)
    keys = options["keys"].split(",") if "keys" in options else None
    chosen = [c for c in claims if keys is None or c.key in keys]
    if keys is not None and {c.key for c in chosen} != set(keys):
        raise ValueError(f"pst-docs: keys {keys}: no such claim among {[c.key for c in claims]}")
    text = claims_markdown(chosen)
    return text[text.index("| claim | where") : text.index("\n\nAt half")]


def _claims(sources: Sources, args: list[str]) -> str:
    text = claims_markdown(_claims_of(sources, args)[0])
    return text[: text.index("\n\n")]


def _halved(sources: Sources, args: list[str]) -> str:
    return halved_markdown(_claims_of(sources, args)[0])


def _holm(sources: Sources, args: list[str]) -> str:
    return holm_markdown(_claims_of(sources, args)[0])


def _differences(sources: Sources, args: list[str]) -> str:
    paths, _ = _options(args)
    by_set = check_every_set(sources.experiments(paths))
    texts = {s.key: {c.key: c.text for c in by_set[s.key]} for s in VERDICT_SETS}
    lines = ["| claim | the paper's settings | pst's extension |", "|---|---|---|"]
    lines += [f"| {texts['paper'][key]} | {paper} | {pst} |" for key, paper, pst in set_differences(by_set)]
    return "\n".join(lines)


KINDS: dict[str, Callable[[Sources, list[str]], str]] = {
    "summary": lambda s, a: summary_markdown(summary(s.one(a).records)),
    "real-world": lambda s, a: real_world_markdown(s.one(a).records),
    "claims": _claims,
    "comparisons": _comparisons,
    "halved": _halved,
    "holm": _holm,
    "differences": _differences,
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
