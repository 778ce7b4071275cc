"""Articulated objects in GAPartNet's format: the taxonomy registry, procedural generators, reading and writing."""
