"""Demonstration data: `Episode`, MCAP datasets (`dataset`) and training windows (`windows`); a task records and reloads its demonstrations (`pst.tasks.Task.record_demos`, `load_demos`)."""
