"""Importance-driven hierarchical radiosity (Hanrahan et al. 1991; Smits et al. 1992)."""
