"""Builders shared by the tests: small datasets, worlds, graphs and run folders (no test module imports another)."""
