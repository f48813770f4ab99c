"""Reproductions of the paper's figures."""
