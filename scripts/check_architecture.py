#!/usr/bin/env python3
"""Checks the architecture rules of src/ (run by .ci/run):

1. no import cycle between files, read from `crate::` and `super::` paths (in `use` lines and
   inline in code); a path through a `mod.rs` that only re-exports an item resolves to the
   file that defines the item;
2. no file over 800 lines;
3. the layers import only downwards (see docs/ARCHITECTURE.md): a file of a lower layer never
   imports a file of a higher one.

Prints the offending cycles / files and exits 1 when a rule is broken.
"""
import os
import re
import sys

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))
MAX_LINES = 800

# Layer of each top-level module: a file may import files of its own layer or lower ones.
LAYERS = {
    "error": 0, "geometry": 0,
    "base": 1,
    "dataset": 2, "odometry": 2,
    "matching": 3, "graph": 3,
    "loop_closing": 4, "maps": 4,
    "eval": 5, "outputs": 5, "sim": 5,
    "config": 6, "validate": 6, "pipeline": 6,
    "cli": 7, "lib": 8, "main": 8,
}


def module_of(path):
    """'src/matching/icp.rs' -> ['matching', 'icp']; 'src/matching/mod.rs' -> ['matching']."""
    rel = os.path.relpath(path, ROOT)[:-3].split(os.sep)
    if rel[-1] == "mod":
        rel = rel[:-1]
    return rel


def file_of(parts):
    """The longest prefix of `parts` that is a file, with the remaining parts."""
    for n in range(len(parts), 0, -1):
        base = os.path.join(ROOT, *parts[:n])
        for candidate in (base + ".rs", os.path.join(base, "mod.rs")):
            if os.path.isfile(candidate):
                return candidate, parts[n:]
    return None, parts


def strip_comments(text):
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(line.split("//")[0] for line in text.splitlines())


def expand_use_tree(prefix, tree):
    """'a::{b, c::{d, e}}' -> ['a::b', 'a::c::d', 'a::c::e']."""
    tree = tree.strip()
    if not tree:
        return []
    m = re.match(r"^((?:\w+::)*)\{(.*)\}$", tree, flags=re.S)
    if not m:
        return [prefix + tree.split(" as ")[0].strip()]
    head, body = m.group(1), m.group(2)
    out, depth, start = [], 0, 0
    for i, ch in enumerate(body + ","):
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        elif ch == "," and depth == 0:
            out += expand_use_tree(prefix + head, body[start:i])
            start = i + 1
    return out


def paths_in(text, module):
    """Every absolute module path (list of segments) that `text` refers to."""
    paths = []
    for m in re.finditer(r"\buse\s+((?:crate|super|self)::[^;]+);", text, flags=re.S):
        paths += expand_use_tree("", re.sub(r"\s+", " ", m.group(1)))
    paths += re.findall(r"(?<![\w:])((?:crate|super)::(?:\w+::)*\w+)", text)
    out = []
    for p in paths:
        parts = [s for s in p.replace(" ", "").split("::") if s]
        if parts[0] == "crate":
            out.append(parts[1:])
        elif parts[0] in ("super", "self"):
            base = list(module)
            while parts and parts[0] in ("super", "self"):
                if parts[0] == "super":
                    base = base[:-1]
                parts = parts[1:]
            out.append(base + parts)
    return [p for p in out if p]


def reexports(mod_file):
    """Items a mod.rs re-exports: item name -> module path it comes from."""
    text = strip_comments(open(mod_file).read())
    module = module_of(mod_file)
    items = {}
    for m in re.finditer(r"\bpub\s+use\s+([^;]+);", text, flags=re.S):
        for p in expand_use_tree("", re.sub(r"\s+", " ", m.group(1))):
            parts = p.split("::")
            if parts[0] == "crate":
                parts = parts[1:]
            elif parts[0] == "self":
                parts = module + parts[1:]
            elif parts[0] != "super":
                parts = module + parts
            items[parts[-1]] = parts[:-1]
    return items


def resolve(parts, seen=0):
    f, rest = file_of(parts)
    if f is None or seen > 5:
        return f
    if f.endswith("mod.rs") and rest:
        origin = reexports(f).get(rest[0])
        if origin is not None:
            return resolve(origin + rest, seen + 1) or f
    return f


def main():
    files = []
    for d, _, names in os.walk(ROOT):
        files += [os.path.join(d, n) for n in names if n.endswith(".rs")]
    files.sort()
    problems = []
    edges = {f: set() for f in files}
    for f in files:
        raw = open(f).read()
        lines = raw.count("\n")
        rel = os.path.relpath(f, ROOT)
        if lines > MAX_LINES:
            problems.append(f"{rel}: {lines} lines (at most {MAX_LINES})")
        text = strip_comments(raw)
        # Test modules may use anything; the architecture is about the library itself.
        text = re.split(r"#\[cfg\(test\)\]\s*mod\s+tests", text)[0]
        module = module_of(f)
        for parts in paths_in(text, module):
            target = resolve(parts)
            if target and target != f:
                # A mod.rs's own `pub mod` / re-export lines are declarations, not imports.
                edges[f].add(os.path.normpath(target))
    rel = lambda p: os.path.relpath(p, ROOT)
    # Layers.
    for f, targets in edges.items():
        src_layer = LAYERS.get(module_of(f)[0] if module_of(f) else "lib")
        for t in targets:
            dst_layer = LAYERS.get(module_of(t)[0] if module_of(t) else "lib")
            if src_layer is None or dst_layer is None:
                problems.append(f"{rel(f)} -> {rel(t)}: module not in a layer (scripts/check_architecture.py)")
            elif dst_layer > src_layer:
                problems.append(f"{rel(f)} -> {rel(t)}: imports upwards (layer {src_layer} -> {dst_layer})")
    # Cycles (Tarjan's strongly connected components).
    index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]
    sys.setrecursionlimit(10000)

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in edges:
                continue
            if w not in index:
                visit(w)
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

    for v in files:
        if v not in index:
            visit(v)
    for comp in sccs:
        problems.append("import cycle: " + " <-> ".join(rel(c) for c in comp))
    for p in problems:
        print(p)
    if problems:
        sys.exit(1)
    print(f"architecture ok: {len(files)} files, no import cycle, none over {MAX_LINES} lines")


if __name__ == "__main__":
    main()
