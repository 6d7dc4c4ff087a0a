"""Tests of pst.envs."""
