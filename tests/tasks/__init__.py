"""Tests of pst.tasks."""
