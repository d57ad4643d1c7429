"""Demonstration data: readers, writers, window sampling, normalisation."""
