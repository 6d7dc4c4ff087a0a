"""Every generated table of README.md and docs/*.md is what the committed run files give
(`pst.eval.docs`; `python scripts/docs_tables.py` rewrites them)."""

from __future__ import annotations

from pathlib import Path

import pytest
from pst.eval.docs import Sources, stale_blocks, update_text

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.fixture(scope="module")
def sources() -> Sources:
    return Sources(ROOT)


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_generated_tables_match_the_run_files(path, sources):
    stale = stale_blocks(path.read_text(), sources)
    assert not stale, f"{path.name}: stale blocks {stale}; run `python scripts/docs_tables.py`"


def test_the_results_tables_are_generated():
    # The tables the claims and the run files give are blocks, not hand-copied numbers.
    results = (ROOT / "docs" / "RESULTS.md").read_text()
    for spec in ("claims docs/runs", "summary docs/runs/pusht-mlp-default", "summary docs/runs/pusht-dp-default"):
        assert f"<!-- pst-docs: {spec} -->" in results
    assert "<!-- pst-docs: rule -->" in (ROOT / "docs" / "SWEEPS.md").read_text()


def test_a_stale_block_is_found_and_rewritten(sources):
    text = "intro\n<!-- pst-docs: rule -->\n| an old table |\n<!-- /pst-docs -->\nafter\n"
    assert stale_blocks(text, sources) == ["rule"]
    new = update_text(text, sources)
    assert "| an old table |" not in new and "| at least | A ≥ B |" in new and new.endswith("after\n")
    assert stale_blocks(new, sources) == [] and update_text(new, sources) == new


def test_an_unknown_kind_is_refused_by_name(sources):
    with pytest.raises(ValueError, match="unknown kind 'tabel'"):
        update_text("<!-- pst-docs: tabel docs/runs -->\n<!-- /pst-docs -->\n", sources)


def test_the_committed_report_is_what_pst_report_gives(monkeypatch):
    # docs/report/ is `pst report docs/runs --out docs/report` (`make docs`), run from the root:
    # its text and claims.json are regenerated here (the figures are not drawn, only named).
    import json

    from pst.eval.claims_tables import check_every_set, claims_json
    from pst.eval.experiments import load_experiments
    from pst.eval.report import render_experiments

    monkeypatch.chdir(ROOT)
    report = ROOT / "docs" / "report"
    experiments = load_experiments(["docs/runs"])
    claims = check_every_set(experiments)

    def drawn(name: str) -> dict[str, str]:
        return {name.removesuffix(".png").rsplit("-", 1)[-1]: name} if (report / name).is_file() else {}

    names = {
        "experiments": [{**drawn(f"{e.slug}-binned.png"), **drawn(f"{e.slug}-heatmaps.png")} for e in experiments],
        **drawn("statistics.png"),
        **drawn("lambda_ablation.png"),
    }
    assert all("binned" in figures for figures in names["experiments"]), "run `make docs`: a figure is missing"
    text = render_experiments(experiments, names, claims)
    assert text == (report / "report.md").read_text(), "docs/report/report.md is stale: run `make docs`"
    assert json.loads(json.dumps(claims_json(claims))) == json.loads((report / "claims.json").read_text())


def test_the_verdict_set_of_a_block_is_named_and_checked(sources):
    paper = update_text("<!-- pst-docs: claims docs/runs at=paper -->\n<!-- /pst-docs -->\n", sources)
    pst = update_text("<!-- pst-docs: claims docs/runs -->\n<!-- /pst-docs -->\n", sources)
    # The paper's set tests "in certain cases" existentially; pst's extension on every task.
    assert "in some experiment" in paper and "in some experiment" not in pst
    with pytest.raises(ValueError, match="at=papers: expected one of paper, pst"):
        update_text("<!-- pst-docs: claims docs/runs at=papers -->\n<!-- /pst-docs -->\n", sources)
    differences = update_text("<!-- pst-docs: differences docs/runs -->\n<!-- /pst-docs -->\n", sources)
    assert "| claim | the paper's settings | pst's extension |" in differences
    holm = update_text("<!-- pst-docs: holm docs/runs at=paper -->\n<!-- /pst-docs -->\n", sources)
    assert "Holm-adjusted over the" in holm
