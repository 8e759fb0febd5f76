"""Figures: matplotlib PNGs (and plotly HTML where interaction helps)."""
