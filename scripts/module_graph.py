#!/usr/bin/env python3
"""The module graph of the project's crates, and the rules the layout keeps.

    scripts/module_graph.py              check the rules; exit 1 naming every break
    scripts/module_graph.py --edges      print every file's dependencies as well
    scripts/module_graph.py --root DIR   check another tree of the same shape (the tests')

A node is a source file (a module); an edge A -> B says A names an item of B: a `use`, a path
such as `crate::x::y`, `super::z` or `child::f`, or a name imported from a module. Declaring a
child (`mod x;`) is not an edge, nor is code under `#[cfg(test)]`. The rules:

1. No cycles among the files of a crate (lib, binary, bricks). A folder's `mod.rs` may use its
   children; a child never uses its parent's own items (shared types live in a sibling file).
2. The lib's top-level modules form no cycle either.
3. A stage (any top-level module but the shared ones below) names another stage only through
   that stage's root (`crate::occlusion::Mask`, what its `mod.rs` re-exports), never one of its
   files: a stage's files are its own. Shared modules (`util`, `gpu`, `store`) are used by
   path, each file a public part.

Standard library only: it parses the source as text (comments, strings and test modules
stripped), which is enough for the `use` forms this project writes.
"""
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = {"util", "gpu", "store"}
IDENT = r"[A-Za-z_][A-Za-z0-9_]*"


def strip(text):
    """Source with comments and the insides of string and char literals blanked (same length,
    newlines kept), so that offsets in it are offsets in the source."""
    out, i, n = list(text), 0, len(text)

    def blank(a, b):
        for k in range(a, min(b, n)):
            if out[k] != "\n":
                out[k] = " "

    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            blank(i, j)
            i = j
        elif text.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if text.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif text.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            blank(i, j)
            i = j
        elif c in "rb" and re.match(r'[rb]r?#*"', text[i:i + 10]) and not (i and re.match(r"\w", text[i - 1])):
            m = re.match(r'(b?r?)(#*)"', text[i:])
            if "r" in m.group(1):
                end = text.find('"' + m.group(2), i + len(m.group(0)))
                end = n if end < 0 else end + 1 + len(m.group(2))
            else:
                end = i + len(m.group(0))
                while end < n and text[end] != '"':
                    end += 2 if text[end] == "\\" else 1
                end += 1
            blank(i + len(m.group(0)), end - 1)
            i = end
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            blank(i + 1, j)
            i = j + 1
        elif c == "'":
            m = re.match(r"'(\\.[^']*|[^\\'])'", text[i:])
            if m:
                blank(i + 1, i + len(m.group(0)) - 1)
                i += len(m.group(0))
            else:  # a lifetime
                i += 1
        else:
            i += 1
    return "".join(out)


def test_spans(code):
    """(start, end) of every `#[cfg(test)] mod x { … }` in stripped code."""
    spans = []
    for m in re.finditer(r"#\[cfg\(test\)\]\s*(pub(\([^)]*\))?\s+)?mod\s+" + IDENT + r"\s*\{", code):
        depth, j = 1, m.end()
        while j < len(code) and depth:
            depth += {"{": 1, "}": -1}.get(code[j], 0)
            j += 1
        spans.append((m.start(), j))
    return spans


def without(text, spans):
    for a, b in reversed(spans):
        text = text[:a] + "\n" * text.count("\n", a, b) + text[b:]
    return text


def read_module(file):
    """(code, doc links) of a file outside its test modules: code stripped of comments and
    literals; the paths its doc comments link to (`[`crate::x::Y`]`, `[text](super::z)`)."""
    text = open(file, encoding="utf-8").read()
    code = strip(text)
    spans = test_spans(code)
    docs = [l for l in without(text, spans).splitlines() if re.match(r"\s*//[/!]", l)]
    links = []
    for line in docs:
        links += re.findall(r"\[`((?:" + IDENT + r")(?:::" + IDENT + r")+)(?:\(\)|!)?`\]", line)
        links += re.findall(r"\]\(((?:" + IDENT + r")(?:::" + IDENT + r")+)\)", line)
    return without(code, spans), links


def use_paths(tree):
    """The paths a use tree names: `a::{b, c::d as e}` -> [(["a","b"], "b"), (["a","c","d"], "e")]."""
    tokens = re.findall(IDENT + r"|::|[{},*]", tree)
    pos = 0

    def parse(prefix):
        nonlocal pos
        found = []
        path = list(prefix)
        while pos < len(tokens):
            t = tokens[pos]
            if t == "{":
                pos += 1
                while pos < len(tokens) and tokens[pos] != "}":
                    found += parse(path)
                    if pos < len(tokens) and tokens[pos] == ",":
                        pos += 1
                pos += 1
                return found
            if t in (",", "}"):
                break
            if t == "::":
                pos += 1
                continue
            if t == "*":
                pos += 1
                found.append((path, None))
                return found
            if t == "as":
                alias = tokens[pos + 1]
                pos += 2
                found.append((path, alias))
                return found
            path = path + [t]
            pos += 1
        if path != list(prefix):
            name = path[-1] if path[-1] != "self" else path[-2] if len(path) > 1 else None
            found.append(([p for p in path if p != "self"] if path[-1] == "self" else path, name))
        return found

    return parse([])


class Crate:
    def __init__(self, name, root_file, externs):
        self.name = name
        self.externs = externs  # crate name -> Crate
        self.files = {}  # module path tuple -> file
        self.walk((), os.path.join(ROOT, root_file), True)

    def walk(self, path, file, owns_dir):
        self.files[path] = file
        code, _ = read_module(file)
        base = os.path.dirname(file) if owns_dir else os.path.splitext(file)[0]
        for m in re.finditer(r"(?m)^\s*(?:#\[[^\]]*\]\s*)*(?:pub(?:\([^)]*\))?\s+)?mod\s+(" + IDENT + r")\s*;", code):
            child = m.group(1)
            single = os.path.join(base, child + ".rs")
            folder = os.path.join(base, child, "mod.rs")
            if os.path.exists(single):
                self.walk(path + (child,), single, False)
            elif os.path.exists(folder):
                self.walk(path + (child,), folder, True)

    def module_of(self, segs):
        """The deepest module a path names."""
        for k in range(len(segs), -1, -1):
            if tuple(segs[:k]) in self.files:
                return tuple(segs[:k])
        return ()


def resolve(crate, module, segs, aliases):
    """(crate, module) a path names from `module`, or None for items outside the project."""
    if not segs:
        return None
    head = segs[0]
    if head == "crate":
        base, rest = (), segs[1:]
    elif head == "super":
        base, rest = module, segs
        while rest and rest[0] == "super":
            base, rest = base[:-1], rest[1:]
    elif head == "self":
        base, rest = module, segs[1:]
    elif head in crate.externs:
        return crate.externs[head], crate.externs[head].module_of(segs[1:])
    elif module + (head,) in crate.files:
        base, rest = module, segs
    elif head in aliases:
        target_crate, target = aliases[head]
        return target_crate, target_crate.module_of(list(target) + segs[1:])
    else:
        return None
    return crate, crate.module_of(list(base) + list(rest))


def dependencies(crate):
    """{module: {(crate name, module)}} of every file of the crate."""
    edges = {}
    for module, file in crate.files.items():
        code, links = read_module(file)
        targets, aliases = set(), {}
        uses = list(re.finditer(r"\buse\s+([^;]+);", code))
        for u in uses:
            for segs, name in use_paths(u.group(1)):
                hit = resolve(crate, module, segs, aliases)
                if not hit:
                    continue
                c, target = hit
                targets.add((c.name, target))
                # A name bound to a module heads later paths (`use super::tf; … tf::Tables`).
                if name and target and target[-1] == segs[-1]:
                    aliases[name] = (c, target)
        body = re.sub(r"\buse\s+[^;]+;", ";", code)
        heads = ["crate", "super", "self"] + list(crate.externs) + list(aliases)
        heads += [m[-1] for m in crate.files if m[:-1] == module and m]
        pattern = r"(?<![\w:])(" + "|".join(map(re.escape, set(heads))) + r")((?:\s*::\s*" + IDENT + r")+)"
        for m in re.finditer(pattern, body):
            segs = [m.group(1)] + re.findall(IDENT, m.group(2))
            hit = resolve(crate, module, segs, aliases)
            if hit:
                targets.add((hit[0].name, hit[1]))
        for link in links:
            hit = resolve(crate, module, link.split("::"), aliases)
            if hit:
                targets.add((hit[0].name, hit[1]))
        targets.discard((crate.name, module))
        edges[module] = targets
    return edges


def cycles(nodes, edges):
    """Strongly connected components of more than one node (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    sys.setrecursionlimit(10000)

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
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
                out.append(sorted(comp))

    for v in nodes:
        if v not in index:
            visit(v)
    return out


def main():
    global ROOT
    if "--root" in sys.argv:
        ROOT = os.path.abspath(sys.argv[sys.argv.index("--root") + 1])
    bricks = Crate("bricks", "bricks/src/lib.rs", {})
    lib = Crate("seisocc", "src/lib.rs", {"bricks": bricks})
    binary = Crate("seisocc-bin", "src/main.rs", {"bricks": bricks, "seisocc": lib})
    rel = lambda f: os.path.relpath(f, ROOT)
    problems = []
    show = "--edges" in sys.argv
    for crate in (bricks, lib, binary):
        deps = dependencies(crate)
        local = {m: {t for c, t in ts if c == crate.name} for m, ts in deps.items()}
        if show:
            for m in sorted(local):
                names = sorted(rel(crate.files[t]) for t in local[m])
                print(f"{rel(crate.files[m])} -> {', '.join(names) or '-'}")
        for comp in cycles(sorted(crate.files), local):
            files = " <-> ".join(rel(crate.files[m]) for m in comp)
            problems.append(f"cycle in {crate.name}: {files}")
        if crate is lib:
            tops = {}
            for m, ts in local.items():
                for t in ts:
                    if m and t and m[0] != t[0]:
                        tops.setdefault(m[0], set()).add(t[0])
                        if t[0] not in SHARED and len(t) > 1:
                            problems.append(
                                f"{rel(crate.files[m])} uses {rel(crate.files[t])}, a file of the "
                                f"stage `{t[0]}`: use what its root re-exports"
                            )
            for comp in cycles(sorted(tops), tops):
                problems.append(f"cycle among top-level modules: {' <-> '.join(comp)}")
    for p in problems:
        print(p)
    if problems:
        print(f"module_graph: {len(problems)} problem(s)")
        return 1
    print("module_graph: no cycles; stages meet only at their roots")
    return 0


if __name__ == "__main__":
    sys.exit(main())
