"""Smoothers over filter results: RTS, unscented RTS, two-filter."""
