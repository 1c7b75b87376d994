"""Smoothers over filter results: RTS, unscented RTS, two-filter, and the particle smoothers (UPS, RBPS, FFBS)."""
