"""Prebuilt circuits, composed from the same public blocks a user has."""

from .paper import PaperConfig, paper_circuit, paper_wires

__all__ = ["PaperConfig", "paper_circuit", "paper_wires"]
