#!/usr/bin/env python3
"""Fails when a source file holds more than LIMIT lines of non-test code.

A file's non-test code is everything before its trailing `#[cfg(test)] mod tests` (or the whole
file where it has none). One file, one concern: a file that outgrows the limit is split by role,
not trimmed.

usage: .ci/file_sizes.py [LIMIT] [DIR ...]   (defaults: 800, src)
"""
import os
import re
import sys

args = sys.argv[1:]
limit = int(args.pop(0)) if args and args[0].isdigit() else 800
dirs = args or [os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")]
test_mod = re.compile(r"^#\[cfg\((all\()?test\b.*\]\s*\n(\s*//.*\n)*\s*mod \w+ \{", re.M)
over = []
for d in dirs:
    for root, _, files in os.walk(d):
        for f in sorted(files):
            if not f.endswith(".rs"):
                continue
            path = os.path.join(root, f)
            text = open(path, encoding="utf-8").read()
            m = test_mod.search(text)
            code = text[: m.start()] if m else text
            n = code.count("\n")
            if n > limit:
                over.append((n, os.path.normpath(path)))
for n, path in sorted(over, reverse=True):
    print(f"{path}: {n} lines of non-test code (limit {limit})")
if over:
    sys.exit(1)
print(f"file_sizes: no file over {limit} lines of non-test code")
