#!/usr/bin/env python3
"""Fails when the library's modules import each other in a circle.

Each file under src/ (but the binary's, src/main.rs and src/bin/) is one module, named by its path
(src/tile/raster.rs -> tile::raster, src/tile/mod.rs -> tile). Every `crate::a::b::…` and
`super::…` path in its code (comments, doc comments and the `#[cfg(test)]` module at its end are
skipped, as are `use crate::{…}` groups' items, each resolved on its own) is an edge to the longest
module that path names (`$crate::` paths in a macro's body are skipped: they resolve where
the macro expands). The crate root (lib.rs) is skipped: it only declares modules and the
`pub use` list. Prints every strongly connected group of two or more modules and exits 1 if any.

usage: .ci/import_cycles.py [SRC_DIR]
"""
import os
import re
import sys

src = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "src")
src = os.path.normpath(src)

modules = {}
for root, _, files in os.walk(src):
    rel_root = os.path.relpath(root, src)
    if rel_root == "bin" or rel_root.startswith("bin" + os.sep):
        continue
    for f in files:
        if not f.endswith(".rs"):
            continue
        rel = os.path.normpath(os.path.join(rel_root, f))
        if rel in ("lib.rs", "main.rs"):
            continue
        parts = rel[:-3].split(os.sep)
        if parts[-1] == "mod":
            parts = parts[:-1]
        modules["::".join(parts)] = os.path.join(root, f)


def code_of(path):
    """The file's code without comments, strings and its trailing test module."""
    text = open(path, encoding="utf-8").read()
    # `#[cfg(test)]` or `#[cfg(all(test, ...))]`, comment lines, then the module.
    m = re.search(
        r"^#\[cfg\((all\()?test\b.*\]\s*\n(\s*//.*\n)*\s*(pub(\(crate\))?\s+)?mod \w+", text, re.M
    )
    if m:
        text = text[: m.start()]
    text = re.sub(r"//[^\n]*", "", text)
    text = re.sub(r'"(\\.|[^"\\])*"', '""', text)
    return text


def expand_groups(text):
    """`crate::a::{b, c::d}` -> `crate::a::b crate::a::c::d` (one level of nesting at a time)."""
    pat = re.compile(r"((?:crate|super|self)(?:::\w+)*)::\{([^{}]*)\}")
    while True:
        new = pat.sub(
            lambda m: " ".join(
                f"{m.group(1)}::{item.strip()}" if item.strip() != "self" else m.group(1)
                for item in m.group(2).split(",")
                if item.strip()
            ),
            text,
        )
        if new == text:
            return text
        text = new


def resolve(path_parts):
    for n in range(len(path_parts), 0, -1):
        name = "::".join(path_parts[:n])
        if name in modules:
            return name
    return None


edges = {m: set() for m in modules}
for mod, path in modules.items():
    here = mod.split("::")
    text = expand_groups(code_of(path))
    for m in re.finditer(r"(?<!\$)\b((?:crate|super)(?:::(?:super|\w+))+)", text):
        parts = m.group(1).split("::")
        if parts[0] == "crate":
            parts = parts[1:]
        else:
            # `super` in module a::b is a, whether b is b.rs or b/mod.rs.
            base = here
            while parts and parts[0] == "super":
                parts = parts[1:]
                base = base[:-1]
            parts = base + parts
        target = resolve(parts)
        if target and target != mod:
            edges[mod].add(target)

# Tarjan's strongly connected components.
index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]


def strong(v):
    index[v] = low[v] = counter[0]
    counter[0] += 1
    stack.append(v)
    on.add(v)
    for w in sorted(edges[v]):
        if w not in index:
            strong(w)
            low[v] = min(low[v], low[w])
        elif w in on:
            low[v] = min(low[v], index[w])
    if low[v] == index[v]:
        comp = []
        while True:
            w = stack.pop()
            on.discard(w)
            comp.append(w)
            if w == v:
                break
        if len(comp) > 1:
            sccs.append(sorted(comp))


sys.setrecursionlimit(10000)
for v in sorted(modules):
    if v not in index:
        strong(v)

if sccs:
    for comp in sccs:
        members = set(comp)
        print("import circle: " + ", ".join(comp))
        for v in comp:
            for w in sorted(edges[v] & members):
                print(f"  {v} -> {w}")
    sys.exit(1)
print(f"import_cycles: {len(modules)} modules, no circle")
