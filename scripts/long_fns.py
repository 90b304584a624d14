#!/usr/bin/env python3
"""List the non-test Rust functions longer than a limit, per crate, and each crate's longest.

    python3 scripts/long_fns.py [--limit 80] [CRATE_DIR ...]

A function's length is its lines from the line of `fn` to its closing brace. Test code is
left out: files named `tests.rs` or `*_tests.rs`, files under a `tests/` folder, items
under `#[cfg(test)]` and functions marked `#[test]`. Exit status 1 if any function is over
the limit.
"""

import argparse
import os
import re
import sys

CRATES = ["proto", "common", "shell", "ros2", "plant", "controller", "netem-proxy",
          "recording", "ispace", "bench", "python"]


def strip(src):
    """The source with comments, strings and char literals blanked (newlines kept)."""
    out = []
    i, n = 0, len(src)
    while i < n:
        c = src[i]
        if src.startswith("//", i):
            j = src.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif src.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if src.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif src.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            out.append(re.sub(r"[^\n]", " ", src[i:j]))
            i = j
        elif c == "r" and re.match(r'r#*"', src[i:i + 20]) and not (i and (src[i - 1].isalnum() or src[i - 1] == "_")):
            m = re.match(r'r(#*)"', src[i:])
            end = '"' + m.group(1)
            j = src.find(end, i + len(m.group(0)))
            j = n if j < 0 else j + len(end)
            out.append(re.sub(r"[^\n]", " ", src[i:j]))
            i = j
        elif c == '"':
            j = i + 1
            while j < n and src[j] != '"':
                j += 2 if src[j] == "\\" else 1
            j += 1
            out.append(re.sub(r"[^\n]", " ", src[i:j]))
            i = j
        elif c == "'":
            # A char literal ('a', '\n', '\u{..}') or a lifetime ('a).
            m = re.match(r"'(\\.[^']*|[^\\'])'", src[i:i + 12])
            if m:
                out.append(" " * len(m.group(0)))
                i += len(m.group(0))
            else:
                out.append(c)
                i += 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def matching(text, open_at):
    depth = 0
    for j in range(open_at, len(text)):
        if text[j] == "{":
            depth += 1
        elif text[j] == "}":
            depth -= 1
            if depth == 0:
                return j
    return len(text) - 1


def test_spans(text):
    """Character spans of items under `#[cfg(test)]` or `#[test]`."""
    spans = []
    for m in re.finditer(r"#\[\s*(cfg\s*\(\s*test\s*\)|test)\s*\]", text):
        brace = text.find("{", m.end())
        semi = text.find(";", m.end())
        if brace < 0 or (0 <= semi < brace):
            continue
        spans.append((m.start(), matching(text, brace)))
    return spans


def functions(path):
    src = open(path, encoding="utf-8").read()
    text = strip(src)
    skip = test_spans(text)
    for m in re.finditer(r"\bfn\s+([A-Za-z_][A-Za-z0-9_]*)", text):
        at = m.start()
        if any(a <= at <= b for a, b in skip):
            continue
        # The body: the first `{` after the signature at bracket depth zero, unless a `;`
        # (a declaration without a body) comes first.
        depth, j = 0, m.end()
        while j < len(text):
            ch = text[j]
            if ch in "([<":
                depth += 1
            elif ch in ")]>":
                depth -= 1 if not (ch == ">" and text[j - 1] == "-") else 0
            elif ch == ";" and depth <= 0:
                j = -1
                break
            elif ch == "{" and depth <= 0:
                break
            j += 1
        if j < 0 or j >= len(text):
            continue
        end = matching(text, j)
        first = text.count("\n", 0, at) + 1
        last = text.count("\n", 0, end) + 1
        yield m.group(1), first, last - first + 1


def is_test_file(rel):
    base = os.path.basename(rel)
    parts = rel.split(os.sep)
    return base == "tests.rs" or base.endswith("_tests.rs") or "tests" in parts[:-1] \
        or "benches" in parts[:-1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--limit", type=int, default=80)
    ap.add_argument("crates", nargs="*", default=CRATES)
    args = ap.parse_args()
    over = 0
    for crate in args.crates:
        found = []
        for root, dirs, files in os.walk(crate):
            dirs[:] = [d for d in dirs if d not in ("target", "tests", "benches")]
            for f in files:
                if not f.endswith(".rs"):
                    continue
                path = os.path.join(root, f)
                if is_test_file(os.path.relpath(path, crate)):
                    continue
                for name, line, length in functions(path):
                    found.append((length, path, line, name))
        if not found:
            continue
        found.sort(reverse=True)
        length, path, line, name = found[0]
        print(f"{crate}: longest {name} ({length} lines, {path}:{line})")
        for length, path, line, name in found:
            if length > args.limit:
                over += 1
                print(f"  {length:4d}  {path}:{line}  {name}")
    print(f"{over} non-test functions over {args.limit} lines")
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
