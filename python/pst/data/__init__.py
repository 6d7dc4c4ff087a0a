"""Demonstration data: `Episode`, MCAP datasets (`dataset`), cached expert demonstrations (`demos`) and training windows (`windows`)."""
