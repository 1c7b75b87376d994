"""Smoothers over filter results: RTS, unscented RTS, two-filter, the adaptive smoothers (AEKS, AUKS and
their NN-aided forms) and the particle smoothers (UPS, RBPS, FFBS)."""
