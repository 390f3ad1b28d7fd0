"""HRDF's value types (FORMAT.md): a floating point formula of numbers, `pi`, + - * / and parentheses, read by a
small recursive-descent parser (never by `eval`); a rotation as nine row-major numbers or a product of Rx/Ry/Rz
terms; a translation as three formulas."""
from __future__ import annotations

import math
import re

import numpy as np

_TOKEN = re.compile(r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<pi>pi)|(?P<op>[-+*/()]))")


def parse_formula(text: str, what: str = "value") -> float:
    """An HRDF floating point formula: numbers, the constant `pi`, + - * / and parentheses."""
    tokens, pos, s = [], 0, str(text)
    while pos < len(s):
        if s[pos:].strip() == "":
            break
        m = _TOKEN.match(s, pos)
        if not m:
            raise ValueError(f"{what}: cannot read {s!r} as a formula (at {s[pos:].strip()!r})")
        if m.group("num") is not None:
            tokens.append(("num", float(m.group("num"))))
        elif m.group("pi") is not None:
            tokens.append(("num", math.pi))
        else:
            tokens.append(("op", m.group("op")))
        pos = m.end()
    k = 0

    def peek():
        return tokens[k] if k < len(tokens) else ("end", None)

    def take():
        nonlocal k
        k += 1
        return tokens[k - 1]

    def expr():
        v = term()
        while peek() in (("op", "+"), ("op", "-")):
            v = v + term() if take()[1] == "+" else v - term()
        return v

    def term():
        v = factor()
        while peek() in (("op", "*"), ("op", "/")):
            if take()[1] == "*":
                v *= factor()
            else:
                d = factor()
                if d == 0:
                    raise ValueError(f"{what}: division by zero in {s!r}")
                v /= d
        return v

    def factor():
        t = take() if k < len(tokens) else ("end", None)
        if t == ("op", "-"):
            return -factor()
        if t == ("op", "+"):
            return factor()
        if t[0] == "num":
            return t[1]
        if t == ("op", "("):
            v = expr()
            if peek() != ("op", ")"):
                raise ValueError(f"{what}: unbalanced parentheses in {s!r}")
            take()
            return v
        raise ValueError(f"{what}: cannot read {s!r} as a formula")

    if not tokens:
        raise ValueError(f"{what}: empty value")
    value = expr()
    if k != len(tokens):
        raise ValueError(f"{what}: cannot read {s!r} as a formula (unexpected {tokens[k][1]!r})")
    if not math.isfinite(value):
        raise ValueError(f"{what}: {s!r} is not finite")
    return float(value)


def _axis_rotation(axis: str, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def parse_rotation(text: str, what: str = "rotation") -> np.ndarray:
    """An HRDF rotation matrix: nine row-major numbers, or a product of Rx(f), Ry(f), Rz(f) terms."""
    s = str(text).strip()
    if s.startswith("R"):
        R, pos = np.eye(3), 0
        while True:
            m = re.compile(r"\s*R([xyz])\s*\(").match(s, pos)
            if not m:
                raise ValueError(f"{what}: cannot read {s!r} (expected Rx(...), Ry(...) or Rz(...))")
            depth, end = 1, m.end()
            while end < len(s) and depth:
                depth += {"(": 1, ")": -1}.get(s[end], 0)
                end += 1
            if depth:
                raise ValueError(f"{what}: unbalanced parentheses in {s!r}")
            R = R @ _axis_rotation(m.group(1), parse_formula(s[m.end():end - 1], what))
            rest = s[end:].strip()
            if not rest:
                return R
            if not rest.startswith("*"):
                raise ValueError(f"{what}: rotation terms are joined by '*', got {rest!r}")
            pos = s.index("*", end) + 1
    parts = s.split()
    if len(parts) != 9:
        raise ValueError(f"{what}: expected 9 numbers (row-major) or Rx/Ry/Rz terms, got {s!r}")
    R = np.array([parse_formula(p, what) for p in parts]).reshape(3, 3)
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError(f"{what}: {s!r} is not a rotation matrix")
    return R


def parse_translation(text: str, what: str = "translation") -> np.ndarray:
    parts = str(text).split()
    if len(parts) != 3:
        raise ValueError(f"{what}: expected 3 numbers x y z, got {text!r}")
    return np.array([parse_formula(p, what) for p in parts])
