"""Parsing delimited numeric text into arrays, with errors that name the file and line."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import DataError, ReadSummary


def read_rows(path, ncols: int | tuple[int, ...], delimiter: str | None = ",", comment: str | None = None,
              header: int = 0, skip_first: int = 0, skip_last: int = 0) -> tuple[list[list[str]], np.ndarray, ReadSummary]:
    """Split the data lines of ``path`` into fields.

    ncols: the allowed field counts. delimiter: None splits on whitespace. comment: lines
    starting with it are not data. header: leading lines to skip as a header. skip_first,
    skip_last: data records to drop at either end (e.g. records cut off when logging started
    or stopped; listed in the summary). Returns (fields per kept line, their 1-based line
    numbers, summary). Blank lines inside the data are an error, as is any wrong field count.
    """
    path = Path(path)
    for name, v in (("header", header), ("skip_first", skip_first), ("skip_last", skip_last)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name} must be a non-negative integer (a count of lines), got {v!r}")
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark is not part of the first line
    except UnicodeDecodeError as e:
        raise DataError(path, 0, f"not a text file ({e.reason})") from None
    lines = text.splitlines()
    allowed = (ncols,) if isinstance(ncols, int) else tuple(ncols)
    data = [(i + 1, ln) for i, ln in enumerate(lines[header:], start=header)
            if not (comment and ln.startswith(comment))]
    while data and not data[-1][1].strip():  # trailing blank lines
        data.pop()
    summary = ReadSummary(path, lines=len(data))
    if skip_first + skip_last > len(data):
        raise DataError(path, 0, f"asked to skip {skip_first + skip_last} of {len(data)} data lines")
    for n, _ in data[:skip_first]:
        summary.skipped.append((n, "skip_first"))
    for n, _ in data[len(data) - skip_last:]:
        summary.skipped.append((n, "skip_last"))
    data = data[skip_first:len(data) - skip_last]
    rows, numbers = [], []
    for n, ln in data:
        fields = ln.strip().split(delimiter) if delimiter else ln.split()
        if len(fields) not in allowed:
            want = " or ".join(map(str, allowed))
            raise DataError(path, n, f"{len(fields)} fields, expected {want}" + (" (blank line)" if not ln.strip() else ""))
        rows.append(fields)
        numbers.append(n)
    if not rows:
        raise DataError(path, 0, "no data lines")
    summary.kept = len(rows)
    return rows, np.asarray(numbers), summary


def read_numeric(path, ncols: int, columns, names, delimiter: str | None = ",", header: int = 0, skip_first: int = 0,
                 skip_last: int = 0) -> tuple[np.ndarray, np.ndarray, ReadSummary]:
    """Float array (n, len(columns)) of the given fields of an all-numeric delimited file, their
    1-based line numbers and the read summary; arguments as :func:`read_rows`.

    Fast path: one ``np.loadtxt`` over the data lines (C parser, about 10x the line-by-line
    path). Whenever it cannot vouch for the result (a blank line, a wrong field count, a
    non-number, a non-finite value, a comment character), the file is read again line by line,
    which raises the line-exact :class:`DataError`.
    """
    fast = _fast_numeric(Path(path), ncols, columns, delimiter, header, skip_first, skip_last)
    if fast is not None:
        return fast
    rows, lines, summary = read_rows(path, ncols, delimiter, header=header, skip_first=skip_first, skip_last=skip_last)
    return numbers(path, rows, lines, columns, names), lines, summary


def _fast_numeric(path: Path, ncols, columns, delimiter, header, skip_first, skip_last):
    for name, v in (("header", header), ("skip_first", skip_first), ("skip_last", skip_last)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            return None  # the slow path names the argument
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError):
        return None
    lines = text.splitlines()
    body = lines[header:]
    while body and not body[-1].strip():
        body.pop()
    n = len(body) - skip_first - skip_last
    if n <= 0:
        return None
    data = body[skip_first:len(body) - skip_last]
    if any(not ln.strip() for ln in data):  # loadtxt would skip a blank line and shift every line number
        return None
    try:
        v = np.loadtxt(data, delimiter=delimiter, comments=None, ndmin=2)  # every field: all lines must agree
    except ValueError:
        return None
    if v.shape != (n, ncols) or not np.isfinite(v).all():
        return None
    v = v[:, list(columns)]
    summary = ReadSummary(path, lines=len(body), kept=n)
    first = header + 1
    summary.skipped += [(first + i, "skip_first") for i in range(skip_first)]
    summary.skipped += [(first + len(body) - skip_last + i, "skip_last") for i in range(skip_last)]
    return v, np.arange(first + skip_first, first + skip_first + n), summary


def numbers(path, rows: list[list[str]], line_numbers: np.ndarray, columns, names) -> np.ndarray:
    """Float array (n, len(columns)) of the given field indices; non-numbers and NaN/inf are
    errors naming the line and the column name."""
    out = np.empty((len(rows), len(columns)))
    for j, (c, name) in enumerate(zip(columns, names)):
        for i, r in enumerate(rows):
            try:
                out[i, j] = float(r[c])
            except ValueError:
                raise DataError(path, int(line_numbers[i]), f"{name} is not a number: {r[c]!r}") from None
        bad = ~np.isfinite(out[:, j])
        if bad.any():
            i = int(np.argmax(bad))
            raise DataError(path, int(line_numbers[i]), f"{name} is not finite: {rows[i][c]!r}")
    return out


def integers(path, values: np.ndarray, line_numbers: np.ndarray, name: str, lo: int = 0) -> np.ndarray:
    """values (n,) as int, each a whole number >= lo, else an error at the first bad line."""
    bad = (values != np.round(values)) | (values < lo)
    if bad.any():
        i = int(np.argmax(bad))
        raise DataError(path, int(line_numbers[i]), f"{name} must be a whole number >= {lo}, got {values[i]!r}")
    return values.astype(int)


def non_negative(path, values: np.ndarray, line_numbers: np.ndarray, names) -> None:
    """values (n, k) >= 0 column by column (standard deviations), else an error naming the line."""
    for j, name in enumerate(names):
        bad = values[:, j] < 0
        if bad.any():
            i = int(np.argmax(bad))
            raise DataError(path, int(line_numbers[i]), f"{name} is a standard deviation and must be >= 0, "
                            f"got {values[i, j]!r}")


def check_times(path, t: np.ndarray, line_numbers: np.ndarray, what: str = "time") -> None:
    """Strictly increasing times, else an error at the first offending line."""
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        kind = "duplicated" if d[i - 1] == 0 else "goes backwards"
        raise DataError(path, int(line_numbers[i]), f"{what} {kind} ({float(t[i - 1])!r} then {float(t[i])!r})")
