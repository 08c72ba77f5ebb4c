"""Gymnasium environments (registered when ``skydodge`` is imported)."""
