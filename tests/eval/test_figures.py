"""The grid of the statistics and λ-ablation figures: policy classes as rows (MLP above the DP),
tasks as columns, a cell per experiment and "not run" where none; the λ ablation holds only
experiments with T2 at two λ or more, the paper's grid's first."""

from __future__ import annotations

from pst.eval.experiments import Experiment
from pst.eval.figures import _seed_counts, ablated, plot_lambda_ablations, policy_task_grid


def _experiment(env: str, policy: str, lams: list[float], in_figure: bool = True, epochs: int = 1) -> Experiment:
    records = [
        {"space": space, "lam": lam, "seed": 0, "split": split, "final_reward": -(lam or 0.0)}
        for space, lam in [("T1", None), *(("T2", lam) for lam in lams)]
        for split in ("id", "ood")
    ]
    return Experiment(
        env=env, policy=policy, profile="default", epochs=epochs, demos=2, demo_seed=0, eval_seed=1000, n_id=1,
        n_ood=1, n_ood_bins=1, records=records, main_lam=lams[0], sources=(), task=None, in_figure=in_figure,
    )  # fmt: skip


def test_the_grid_puts_the_mlp_above_the_dp_and_leaves_a_missing_cell_empty():
    dp_a, mlp_a, mlp_b = (
        _experiment("a", "diffusion", [1, 2]),
        _experiment("a", "mlp", [1, 2]),
        _experiment("b", "mlp", [1, 2]),
    )
    policies, columns, cells = policy_task_grid([dp_a, mlp_a, mlp_b])
    assert policies == ["mlp", "diffusion"]
    assert columns == [dp_a.data_key, mlp_b.data_key]
    assert cells == {("diffusion", dp_a.data_key): dp_a, ("mlp", mlp_a.data_key): mlp_a, ("mlp", mlp_b.data_key): mlp_b}
    assert ("diffusion", mlp_b.data_key) not in cells  # drawn "not run"


def test_the_ablation_keeps_two_lambdas_or_more_and_prefers_the_papers_grid():
    single = _experiment("a", "diffusion", [1])
    side = _experiment("a", "mlp", [1, 2, 3], in_figure=False, epochs=2)
    grid = _experiment("a", "mlp", [1, 2])
    assert ablated([single, side, grid]) == [grid, side]
    _, _, cells = policy_task_grid(ablated([single, side, grid]))
    assert cells == {("mlp", grid.data_key): grid}


def test_no_ablation_no_figure(tmp_path):
    assert plot_lambda_ablations([_experiment("a", "mlp", [1])], tmp_path / "f.png") is None
    assert plot_lambda_ablations([_experiment("a", "mlp", [1, 2])], tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"


def test_a_panel_names_the_seeds_of_each_line_where_they_differ():
    def records(space, seeds):
        return [{"space": space, "lam": None, "seed": s, "split": "id"} for s in seeds]

    drawn = {("P", None): "P", ("T1", None): "T1"}
    assert _seed_counts(records("P", range(5)) + records("T1", range(3)), drawn) == "3-5"
    assert _seed_counts(records("P", range(3)) + records("T1", range(3)), drawn) == "3"
