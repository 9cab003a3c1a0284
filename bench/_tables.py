"""Tables in a benchmark's printed output, as numbers keyed by table, row and column.

``parse_tables(text)`` returns ``{table: {row: {column: value}}}`` (insertion-ordered) for
the two styles the bench/ scripts print:

* pipe tables (bench/noise.py): ``| name | threads | Msamples/s | vs FastNoiseLite | note``,
  an optional ``|---|---|`` rule, then ``| ... | 1.00 | 123.45 | 1.23x | text`` rows;
* space-aligned tables (bench/render.py): a header of column names without numbers
  (``case  geometry ms ... total ms  fps``) directly followed by rows of a text label and
  numbers (``marble: warm   1.20  30.10 ...  25.3``).

Conventions:

* ``table`` is the nearest line of text above the header (blank lines skipped, at most
  ``TITLE_LOOKBACK`` lines up), else the header itself; a second table of the same key
  becomes ``"key #2"``. ``row`` is the label: the row's leading text (pipe: its leading
  non-numeric cells joined by " / "); a repeated label in one table becomes ``"label #2"``.
* A number is a token such as ``12``, ``-1.5e3``, ``1.23x``, ``x1.26``, ``45%``, ``12.3ms``,
  ``(0.5)``; the value is the number without its unit (``1.23x`` -> 1.23). ``-``, ``n/a``,
  ``nan`` and ``inf`` hold a column's place without a value (no NaN/Inf in the result).
* Space-aligned header words are grouped into column names: a unit word (``ms``, ``s``,
  ``%``, ``x``, ``MiB``, ...), bare or in brackets, joins the word before it, so
  ``geometry ms evaluate ms fps`` is three columns. The header's leading columns whose
  place holds text in most rows belong to the label; the numbers of a row then fill the
  other columns in order (extra numbers: columns ``"col N"``), up to the first text word
  after them (trailing notes are ignored); a line with numbers for fewer than half the
  columns is no row (a message that contains a number).
* A table ends at a blank line or at the next header; other lines without numbers inside a
  table (a failed case's message) are skipped. Lines outside tables are ignored.
"""

from __future__ import annotations

import math
import re

TITLE_LOOKBACK = 3
_NUM = re.compile(
    r"^[(\[]?(?:x|×)?([-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)"
    r"(x|×|%|ms|s|us|µs|ns|fps|MiB|GiB|KiB|MB|GB|kB)?[)\],;]?$")
_BLANK_CELL = {"-", "–", "—", "n/a", "na", "nan", "inf", "-inf", "+inf"}
_UNIT_WORDS = {"ms", "s", "us", "µs", "ns", "%", "x", "×", "mib", "gib", "kib", "mb",
               "gb", "kb", "/s"}


def number(token: str) -> float | None:
    """The value of a number token (unit or ``x`` stripped), None when it is not one."""
    t = token.strip()
    m = _NUM.match(t)
    if not m or (t[0] in "([") != (t.rstrip(",;")[-1] in ")]"):
        return None
    v = float(m.group(1))
    return v if math.isfinite(v) else None


def _is_blank_cell(token: str) -> bool:
    return token.strip().lower() in _BLANK_CELL


def _is_value(token: str) -> bool:
    return number(token) is not None or _is_blank_cell(token)


def _tokens(line: str) -> list[tuple[int, int, str]]:
    """(start, end, text) of every whitespace-separated word."""
    return [(m.start(), m.end(), m.group()) for m in re.finditer(r"\S+", line)]


def _columns(header: str) -> list[tuple[int, int, str]]:
    """Column names of a space-aligned header, with their character spans."""
    cols: list[list] = []
    for a, b, w in _tokens(header):
        joins = w.lower().strip("()[]") in _UNIT_WORDS
        if cols and joins:
            cols[-1][1], cols[-1][2] = b, f"{cols[-1][2]} {w}"
        else:
            cols.append([a, b, w])
    return [tuple(c) for c in cols]


def _pipe_cells(line: str) -> list[str] | None:
    s = line.strip()
    if not s.startswith("|"):
        return None
    cells = [c.strip() for c in s.strip("|").split("|")]
    return cells


def _is_rule(cells: list[str]) -> bool:
    return all(re.fullmatch(r":?-{2,}:?", c) or c == "" for c in cells) and any(cells)


def _is_space_header(line: str) -> bool:
    toks = _tokens(line)
    return (len(toks) >= 2 and not line.lstrip().startswith("|")
            and all(number(t[2]) is None for t in toks))


def _has_number(line: str) -> bool:
    return any(number(t[2]) is not None for t in _tokens(line))


def _unique(key: str, taken) -> str:
    if key not in taken:
        return key
    k = 2
    while f"{key} #{k}" in taken:
        k += 1
    return f"{key} #{k}"


def _title(lines: list[str], i: int, used: set[int], fallback: str) -> str:
    """The nearest text line above line i that is not part of a table, else ``fallback``."""
    for j in range(i - 1, max(-1, i - 1 - TITLE_LOOKBACK), -1):
        if lines[j].strip():
            ok = j not in used and not lines[j].lstrip().startswith("|")
            return lines[j].strip() if ok else fallback
    return fallback


def _parse_pipe(lines, i, header):
    """Rows of the pipe table whose header cells are ``header`` (line i): (rows, next i)."""
    rows: dict[str, dict[str, float]] = {}
    i += 1
    while i < len(lines):
        cells = _pipe_cells(lines[i])
        if cells is None:
            break
        i += 1
        if _is_rule(cells):
            continue
        k = 0
        while k < len(cells) and number(cells[k]) is None and not _is_blank_cell(cells[k]):
            k += 1
        if k == len(cells) or k == 0:
            continue
        label = " / ".join(c for c in cells[:k] if c)
        vals = {}
        for j in range(k, len(cells)):
            v = number(cells[j])
            if v is not None:
                name = header[j] if j < len(header) and header[j] else f"col {j + 1}"
                vals[name] = v
        if vals:
            rows[_unique(label, rows)] = vals
    return rows, i


def _label_columns(cols, rows_toks) -> int:
    """How many leading header columns hold the row label (at least 1)."""
    n = 1
    for a, b, _ in cols[1:]:
        text = num = 0
        for toks in rows_toks:
            over = [t for t in toks if t[0] < b + 1 and t[1] > a - 1]
            if over and all(_is_value(t[2]) for t in over):
                num += 1
            elif over:
                text += 1
        if text <= num:
            break
        n += 1
    return n


def _parse_space(lines, i):
    """Rows of the space-aligned table with its header on line i: (rows, next i)."""
    cols = _columns(lines[i])
    body = []
    j = i + 1
    while j < len(lines) and lines[j].strip() and not lines[j].lstrip().startswith("|"):
        if _is_space_header(lines[j]) and j + 1 < len(lines) and _has_number(lines[j + 1]):
            break
        body.append(lines[j])
        j += 1
    rows_toks = [_tokens(s) for s in body if _has_number(s)]
    n_label = _label_columns(cols, rows_toks)
    if n_label == len(cols):  # no column of numbers: prose, not a table
        return {}, j
    start = cols[n_label][0]
    names = [c[2] for c in cols[n_label:]]
    rows: dict[str, dict[str, float]] = {}
    for toks in rows_toks:
        k = 0
        while k < len(toks) and (toks[k][0] < start or not _is_value(toks[k][2])):
            k += 1
        label = " ".join(t[2] for t in toks[:k])
        if not label:
            continue
        vals, run = {}, 0
        for n, (_, _, w) in enumerate(toks[k:]):
            if not _is_value(w):
                break
            run += 1
            v = number(w)
            if v is not None:
                vals[names[n] if n < len(names) else f"col {n_label + n + 1}"] = v
        if vals and 2 * run >= len(names):  # fewer: a message with a number, no row
            rows[_unique(label, rows)] = vals
    return rows, j


def parse_tables(text: str) -> dict[str, dict[str, dict[str, float]]]:
    """Every table of ``text`` as {table: {row label: {column: value}}} (see the module)."""
    lines = text.splitlines()
    tables: dict[str, dict[str, dict[str, float]]] = {}
    used: set[int] = set()  # lines that belong to a table (never a title)
    i = 0
    while i < len(lines):
        line = lines[i]
        cells = _pipe_cells(line)
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if cells is not None and all(number(c) is None for c in cells) and len(cells) >= 2:
            rows, end = _parse_pipe(lines, i, cells)
            fallback = " | ".join(c for c in cells if c)
        elif _is_space_header(line) and _has_number(nxt) and not nxt.lstrip().startswith("|"):
            rows, end = _parse_space(lines, i)
            fallback = " ".join(line.split())
        else:
            i += 1
            continue
        if rows:
            tables[_unique(_title(lines, i, used, fallback), tables)] = rows
            used.update(range(i, end))
        i = max(end, i + 1)
    return tables
