"""Where each key of a TOML text is written: the line of every key path (``forces[0].particles[1]``), for the
line numbers of scene errors.

A small scanner over text that tomllib has already parsed: it follows ``[table]`` and ``[[array]]`` headers,
dotted and quoted keys, and descends into arrays and inline tables, so an element or an inline key has its own
line."""
from __future__ import annotations

import bisect
import re
import tomllib

_BARE = re.compile(r"[A-Za-z0-9_-]+")
_SCALAR = re.compile(r"[^,\]}\n\r#]*")
_KEY_PART = re.compile(r"\[(\d+)\]|([^.\[\]]+)")

Path = tuple  # of str (table keys) and int (array indices), as in the parsed data


class _Scanner:
    def __init__(self, text: str):
        self.s = text
        self.i = 0
        self.newlines = [k for k, c in enumerate(text) if c == "\n"]
        self.lines: dict[Path, int] = {}

    def line(self, pos: int) -> int:
        return bisect.bisect_left(self.newlines, pos) + 1

    def record(self, path: Path, pos: int) -> None:
        self.lines.setdefault(path, self.line(pos))

    def peek(self, k: int = 0) -> str:
        return self.s[self.i + k] if self.i + k < len(self.s) else ""

    def skip(self, newlines: bool = True) -> None:
        """Past spaces, tabs, comments and (if ``newlines``) line ends."""
        while self.i < len(self.s):
            c = self.s[self.i]
            if c in " \t" or (newlines and c in "\r\n"):
                self.i += 1
            elif c == "#":
                end = self.s.find("\n", self.i)
                self.i = len(self.s) if end < 0 else end
            else:
                return

    def string(self) -> str:
        """Past one string of any of the four kinds; returns its raw text (quotes included)."""
        s, start = self.s, self.i
        quote = s[start]
        if s.startswith(quote * 3, start):
            end = start + 3
            while True:
                end = s.index(quote * 3, end)
                if quote == "'" or not _escaped(s, end):
                    break
                end += 1
            while s.startswith(quote, end + 3):  # up to two quotes of the content may end it
                end += 1
            self.i = end + 3
        else:
            end = start + 1
            while s[end] != quote or (quote == '"' and _escaped(s, end)):
                end += 1
            self.i = end + 1
        return s[start:self.i]

    def keys(self) -> list[str]:
        """A dotted key (bare or quoted parts)."""
        out = []
        while True:
            self.skip(newlines=False)
            if self.peek() in "\"'":
                raw = self.string()
                out.append(tomllib.loads(f"k = {raw}")["k"])
            else:
                m = _BARE.match(self.s, self.i)
                if m is None:
                    raise ValueError("not a key")
                out.append(m.group())
                self.i = m.end()
            self.skip(newlines=False)
            if self.peek() != ".":
                return out
            self.i += 1

    def key_value(self, table: Path) -> None:
        start = self.i
        keys = self.keys()
        for k in range(1, len(keys) + 1):
            self.record(table + tuple(keys[:k]), start)
        self.skip(newlines=False)
        if self.peek() != "=":
            raise ValueError("expected '='")
        self.i += 1
        self.skip(newlines=False)
        self.value(table + tuple(keys))

    def value(self, path: Path) -> None:
        c = self.peek()
        if c in "\"'":
            self.string()
        elif c == "[":
            self.i += 1
            k = 0
            while True:
                self.skip()
                if self.peek() in ("]", ""):
                    self.i += 1
                    return
                start = self.i
                self.record(path + (k,), start)
                self.value(path + (k,))
                k += 1
                self.skip()
                if self.peek() == ",":
                    self.i += 1
                elif self.i == start:
                    raise ValueError("not a value")
        elif c == "{":
            self.i += 1
            while True:
                self.skip()
                if self.peek() in ("}", ""):
                    self.i += 1
                    return
                self.key_value(path)
                self.skip()
                if self.peek() == ",":
                    self.i += 1
        else:
            self.i = _SCALAR.match(self.s, self.i).end()

    def document(self) -> None:
        table: Path = ()
        arrays: dict[Path, int] = {}  # each array of tables (its concrete path): its tables so far
        while True:
            self.skip()
            if self.i >= len(self.s):
                return
            if self.peek() != "[":
                self.key_value(table)
                continue
            start = self.i
            double = self.peek(1) == "["
            self.i += 2 if double else 1
            names = self.keys()
            self.i += 2 if double else 1
            path: Path = ()
            for name in names[:-1]:  # a header's parents are the last table of each array of tables
                path += (name,)
                if path in arrays:
                    path += (arrays[path] - 1,)
            path += (names[-1],)
            self.record(path, start)
            if double:
                arrays[path] = arrays.get(path, 0) + 1
                path += (arrays[path] - 1,)
                self.record(path, start)
            table = path


def _escaped(s: str, pos: int) -> bool:
    """Whether the character at ``pos`` follows an odd number of backslashes."""
    k = pos
    while k > 0 and s[k - 1] == "\\":
        k -= 1
    return (pos - k) % 2 == 1


def key_lines(text: str) -> dict[Path, int]:
    """The line (1-based) where each key path of ``text`` is written: tables at their header, keys at their
    ``key =``, array elements where they start. A scan cut short by text it does not follow keeps what it
    found before."""
    scanner = _Scanner(text)
    try:
        scanner.document()
    except (ValueError, IndexError):
        pass
    return scanner.lines


def parse_key(key: str) -> Path:
    """``forces[2].pairs[0]`` -> ("forces", 2, "pairs", 0)."""
    return tuple(int(index) if index else name for index, name in _KEY_PART.findall(key))


def locate(lines: dict[Path, int], key: str) -> int | None:
    """The line of ``key`` in ``lines`` (``key_lines``), or of its nearest enclosing key that is written
    there (a missing key: its table); None when not even the first part is."""
    path = parse_key(key)
    for k in range(len(path), 0, -1):
        if path[:k] in lines:
            return lines[path[:k]]
    return None
