"""Tests of pst.deploy."""
