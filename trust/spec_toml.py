"""The TOML layer of a study file: reading it, ``extend`` chains, problems with key and line.

:func:`_toml` parses the text with ``tomllib`` (data only, nothing is executed) and
:func:`_extended` resolves ``extend = "base.toml"`` chains (tables merged key by key, other
values replaced: :func:`_merge`).  :class:`_LineIndex` / :class:`_ChainIndex` map dotted key
paths to their line (in the file, or in the base file that set them), so that every problem is
a :class:`SpecIssue` with key and line; :class:`SpecError` lists them all.  :class:`_Checker`
checks values (tables, numbers, strings, integers) and records the problems it finds.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["SpecError", "SpecIssue"]


# --------------------------------------------------------------------------------------------
# Problems with key and line
@dataclass(frozen=True)
class SpecIssue:
    """One problem in a study file: dotted ``key``, 1-based ``line`` (or None), ``message``."""

    key: str
    line: int | None
    message: str
    source: str | None = None  # the file of the line when it is not the study's own (extend)

    def __str__(self) -> str:
        where = f"line {self.line}: " if self.line else ""
        if self.source:
            where = f"{self.source}:{self.line}: " if self.line else f"{self.source}: "
        return f"{where}{self.key}: {self.message}"


class SpecError(ValueError):
    """Invalid study specification; ``issues`` lists every problem found."""

    def __init__(self, source: str, issues: Sequence[SpecIssue]):
        self.source = source
        self.issues = list(issues)
        text = "\n".join(
            f"  {i.source or source}:{i.line}: {i.key}: {i.message}"
            if i.line
            else f"  {i.source or source}: {i.key}: {i.message}"
            for i in self.issues
        )
        super().__init__(
            f"invalid study specification {source} ({len(self.issues)} problem(s)):\n{text}"
        )


_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]\[#]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(
    r"""^\s*((?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*')(?:\s*\.\s*(?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*'))*)\s*="""
)


def _split_key(text: str) -> list[str]:
    parts = re.findall(r"""[A-Za-z0-9_\-]+|"[^"]*"|'[^']*'""", text)
    return [p[1:-1] if p[:1] in "\"'" else p for p in parts]


class _LineIndex:
    """Best-effort map from key paths to line numbers of a TOML text (for error messages)."""

    def __init__(self, text: str):
        self.lines: dict[tuple, int] = {}
        counts: dict[tuple, int] = {}
        current: tuple = ()
        for no, line in enumerate(text.splitlines(), start=1):
            m = _HEADER.match(line)
            if m and not _KEY.match(line):
                path = tuple(_split_key(m.group(2)))
                if m.group(1) == "[[":
                    n = counts.get(path, 0)
                    counts[path] = n + 1
                    current = (*path, n)
                else:
                    current = path
                self.lines.setdefault(current, no)
                continue
            k = _KEY.match(line)
            if k:
                self.lines.setdefault((*current, *_split_key(k.group(1))), no)

    def find(self, path: Sequence) -> int | None:
        return self.find_depth(path)[1]

    def find_depth(self, path: Sequence) -> tuple[int, int | None]:
        """``(length of the longest prefix of path with a line, that line)``."""
        path = tuple(path)
        while path:
            if path in self.lines:
                return len(path), self.lines[path]
            path = path[:-1]
        return 0, None


class _ChainIndex:
    """Line index over a file and the files it extends: the most specific match wins."""

    def __init__(self, chain: Sequence[tuple[str | None, _LineIndex]]):
        self.chain = list(chain)  # the study's own file first, with source None

    def locate(self, path: Sequence) -> tuple[int | None, str | None]:
        best = (0, None, None)
        for source, index in self.chain:
            depth, line = index.find_depth(path)
            if depth > best[0]:
                best = (depth, line, source)
        return best[1], best[2]

    def find(self, path: Sequence) -> int | None:
        return self.locate(path)[0]


def _fmt_path(path: Sequence) -> str:
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out or "<top>"


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _tname(v: Any) -> str:
    return {dict: "table", list: "array", str: "string", bool: "boolean"}.get(
        type(v), type(v).__name__
    )


class _Checker:
    def __init__(self, index: _LineIndex):
        self.index = index
        self.issues: list[SpecIssue] = []

    def err(self, path: Sequence, msg: str) -> None:
        if isinstance(self.index, _ChainIndex):
            line, source = self.index.locate(path)
            self.issues.append(SpecIssue(_fmt_path(path), line, msg, source))
            return
        self.issues.append(SpecIssue(_fmt_path(path), self.index.find(path), msg))

    def table(
        self, v: Any, path: Sequence, allowed: set[str], required: Sequence[str] = ()
    ) -> dict:
        if not isinstance(v, dict):
            self.err(path, f"expected a table, got {_tname(v)}")
            return {}
        for k in v:
            if k not in allowed:
                self.err(
                    (*path, k),
                    f"unknown key; expected one of {', '.join(sorted(allowed))}",
                )
        for k in required:
            if k not in v:
                self.err((*path, k), "missing (required)")
        return v

    def num(
        self,
        t: dict,
        key: str,
        path: Sequence,
        *,
        required: bool = False,
        positive: bool = False,
        nonneg: bool = False,
        default: Any = None,
    ) -> float | None:
        if key not in t:
            if required:
                self.err((*path, key), "missing (required number)")
            return default
        v = t[key]
        if not _is_num(v):
            self.err((*path, key), f"expected a finite number, got {_tname(v)} {v!r}")
            return default
        if positive and not v > 0:
            self.err((*path, key), f"expected a number > 0, got {v!r}")
            return default
        if nonneg and v < 0:
            self.err((*path, key), f"expected a number >= 0, got {v!r}")
            return default
        return float(v)

    def string(
        self,
        t: dict,
        key: str,
        path: Sequence,
        *,
        required: bool = False,
        choices: Sequence[str] | None = None,
        default: Any = None,
    ) -> Any:
        if key not in t:
            if required:
                extra = f" (one of {', '.join(repr(c) for c in choices)})" if choices else ""
                self.err((*path, key), f"missing (required string{extra})")
            return default
        v = t[key]
        if not isinstance(v, str):
            self.err((*path, key), f"expected a string, got {_tname(v)} {v!r}")
            return default
        if choices is not None and v not in choices:
            self.err(
                (*path, key), f"expected one of {', '.join(repr(c) for c in choices)}; got {v!r}"
            )
            return default
        return v

    def integer(
        self,
        t: dict,
        key: str,
        path: Sequence,
        *,
        minimum: int = 0,
        required: bool = False,
        default: Any = None,
    ) -> int | None:
        if key not in t:
            if required:
                self.err((*path, key), f"missing (required integer >= {minimum})")
            return default
        v = t[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
            self.err((*path, key), f"expected an integer >= {minimum}, got {v!r}")
            return default
        return int(v)


# --------------------------------------------------------------------------------------------
# Reading: the TOML text and its extend chain
def _toml(text: str, source: str, main: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        issue = SpecIssue(
            "<syntax>",
            int(m.group(1)) if m else None,
            f"TOML syntax: {exc}",
            None if source == main else source,
        )
        raise SpecError(main, [issue]) from exc


def _merge(base: dict, top: dict) -> dict:
    """``base`` changed by ``top``: tables merged recursively, other values replaced."""
    out = dict(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _extended(raw: dict, own: str, main: str, chain: list, seen: tuple) -> dict:
    """Resolve ``extend`` of ``raw`` (read from file ``own``; ``main`` is the study's file);
    appends each base's line index to ``chain``."""
    if "extend" not in raw:
        return raw
    ext = raw.pop("extend")
    if not isinstance(ext, str) or not ext.strip():
        line = chain[-1][1].find(("extend",))
        raise SpecError(
            main,
            [
                SpecIssue(
                    "extend",
                    line,
                    f"expected the path of a study file, got {ext!r}",
                    None if own == main else own,
                )
            ],
        )
    here = Path(own).parent if own not in ("<string>", "") else Path.cwd()
    base_path = (here / ext).resolve()
    if str(base_path) in seen:
        raise SpecError(
            main,
            [
                SpecIssue(
                    "extend",
                    chain[-1][1].find(("extend",)),
                    f"{ext!r} extends back to itself ({' -> '.join([*seen, str(base_path)])})",
                    None if own == main else own,
                )
            ],
        )
    try:
        text = base_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(
            main,
            [
                SpecIssue(
                    "extend",
                    chain[-1][1].find(("extend",)),
                    f"cannot read {ext!r}: {exc}",
                    None if own == main else own,
                )
            ],
        ) from exc
    base_raw = _toml(text, str(base_path), main)
    chain.append((str(base_path), _LineIndex(text)))
    base_raw = _extended(base_raw, str(base_path), main, chain, (*seen, str(base_path)))
    return _merge(base_raw, raw)
