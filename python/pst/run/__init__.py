"""Running experiments: the main job behind `train.py` and `pst sweep`'s grid of it.

config      RunConfig, make_run_config (a profile and overrides resolved), the (space, λ)
            variants of a run and the one rule naming their directories (`tag`)
job         one run of the main job: demonstrations (cached), λ from them, trainings,
            evaluation on fixed starts, results.json and the report; resumable
schedule    the trainings of a run: one after another, or several at once on the pool
pool        the one spawn process pool (the trainings of a run, the runs of a sweep)
sweep       `pst sweep`: a grid of one-training runs on the pool or on Ray
index       a sweep directory's index, lock and per-run state (`pst sweep --status`)
"""
