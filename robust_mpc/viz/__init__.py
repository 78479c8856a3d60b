"""Visualisation: matplotlib figures and Meshcat replay (live and standalone HTML)."""
