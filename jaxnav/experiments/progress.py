"""Chunking of Monte Carlo batches, with a progress bar over the chunks."""

from __future__ import annotations

import sys
from collections.abc import Iterator

from tqdm import tqdm  # text bars on stderr (tqdm.auto wants ipywidgets in notebooks)


def chunked(batch, size: int, progress: bool = True, desc: str = "") -> Iterator:
    """Yield consecutive slices of length ``size`` (the last may be shorter) along axis 0,
    with a tqdm bar on stderr counting items when ``progress`` is true."""
    total = len(batch)
    with tqdm(total=total, desc=desc, unit="run", disable=not progress, file=sys.stderr) as bar:
        for start in range(0, total, size):
            part = batch[start:start + size]
            yield part
            bar.update(len(part))
