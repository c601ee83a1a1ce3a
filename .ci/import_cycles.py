#!/usr/bin/env python3
"""Circles of imports between the files of each crate of the workspace.

A file imports another when one of its `use` declarations, or a path in its code, names
an item of the other's module: `crate::a::b::X`, `super::x::Y`, `self::x::Z`, or a child
module declared in the file (`mod x;` then `x::Z`). The imported file is the longest
prefix of the path that is a module file. Files whose modules import each other, directly
or through others (a strongly connected component of more than one file), are a circle;
the script names each and exits with 1. Test modules (`#[cfg(test)] mod tests { … }`
inside a file) are left out: a test may use its parent.

Usage: import_cycles.py [--why] [workspace root]   (default: the current directory; --why
prints the paths behind each import of a circle)
"""
import os
import re
import sys


def strip(text):
    """The code without comments and string literals (their contents blanked)."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            depth, i = 1, i + 2
            while i < n and depth:
                if text.startswith("/*", i):
                    depth, i = depth + 1, i + 2
                elif text.startswith("*/", i):
                    depth, i = depth - 1, i + 2
                else:
                    i += 1
        elif c == "r" and re.match(r'r#*"', text[i:i + 10]) and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            m = re.match(r'r(#*)"', text[i:])
            end = text.find('"' + m.group(1), i + len(m.group(0)))
            i = n if end < 0 else end + 1 + len(m.group(1))
            out.append('""')
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            i = j + 1
            out.append('""')
        elif c == "'" and re.match(r"'(\\.|[^\\'])'", text[i:i + 4]):
            i += len(re.match(r"'(\\.|[^\\'])'", text[i:]).group(0))
            out.append("' '")
        else:
            out.append(c)
            i += 1
    return "".join(out)


def drop_test_modules(code):
    """The code without `#[cfg(test)] mod name { … }` blocks."""
    while True:
        m = re.search(r"#\[cfg\(test\)\]\s*(#\[[^\]]*\]\s*)*(pub(\([^)]*\))?\s+)?mod\s+\w+\s*\{", code)
        if not m:
            return code
        depth, i = 1, m.end()
        while i < len(code) and depth:
            depth += {"{": 1, "}": -1}.get(code[i], 0)
            i += 1
        code = code[:m.start()] + code[i:]


def expand(tree):
    """`a::{b, c::{d, e}}` → [a::b, a::c::d, a::c::e] (aliases and globs dropped)."""
    tree = re.sub(r"\s+", "", tree)
    m = re.match(r"^(.*?)\{(.*)\}$", tree)
    if not m:
        return [re.sub(r"as\w+$", "", tree.split(" as ")[0])]
    prefix, inner = m.group(1), m.group(2)
    parts, depth, cur = [], 0, ""
    for ch in inner:
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
            continue
        depth += {"{": 1, "}": -1}.get(ch, 0)
        cur += ch
    parts.append(cur)
    return [p2 for p in parts if p for p2 in expand(prefix + p)]


def modules_of(src):
    """Module path (tuple) → file, for every .rs file under a crate's src/."""
    mods = {}
    for root, _, files in os.walk(src):
        for f in files:
            if not f.endswith(".rs"):
                continue
            rel = os.path.relpath(os.path.join(root, f), src)[:-3].split(os.sep)
            if rel[-1] == "mod":
                rel = rel[:-1]
            if rel in (["lib"], ["main"]):
                rel = []
            elif rel[0] == "bin":
                continue  # binaries are crates of their own
            mods[tuple(rel)] = os.path.join(root, f)
    return mods


ITEM = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?(?:unsafe\s+|async\s+|const\s+(?=fn))*"
                  r"(?:struct|enum|fn|const|static|type|trait|union|mod)\s+(\w+)", re.M)
MACRO = re.compile(r"^\s*macro_rules!\s*(\w+)", re.M)


def absolute(mod, seg, children):
    """The path `seg` named in module `mod` as a path from the crate root, or None."""
    if not seg:
        return None
    if seg[0] == "crate":
        return seg[1:]
    if seg[0] in ("super", "self"):
        base = list(mod)
        seg = list(seg)
        while seg and seg[0] in ("super", "self"):
            if seg.pop(0) == "super":
                base = base[:-1]
        return base + seg
    if seg[0] in children:
        return list(mod) + list(seg)
    return None


class Crate:
    def __init__(self, mods):
        self.mods = mods
        self.code, self.children, self.defines, self.reexports, self.globs = {}, {}, {}, {}, {}
        self.why = {}
        for mod, path in mods.items():
            code = drop_test_modules(strip(open(path, encoding="utf-8").read()))
            self.code[mod] = code
            self.children[mod] = set(re.findall(r"^\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+(\w+)\s*;", code, re.M))
            self.defines[mod] = set(ITEM.findall(code)) | set(MACRO.findall(code))
            re_named, re_glob = {}, []
            for m in re.finditer(r"\bpub(?:\([^)]*\))?\s+use\s+([^;]+);", code):
                for p in expand(m.group(1)):
                    seg = [x for x in p.split("::") if x]
                    full = absolute(mod, seg, self.children[mod])
                    if full is None:
                        continue
                    if full[-1] == "*":
                        re_glob.append(tuple(full[:-1]))
                    else:
                        alias = re.search(r"\bas\s+(\w+)", p)
                        re_named[alias.group(1) if alias else full[-1]] = full
            self.reexports[mod], self.globs[mod] = re_named, re_glob

    def target(self, full, depth=0):
        """The module file that defines what `full` names."""
        for k in range(len(full), -1, -1):
            t = tuple(full[:k])
            if t not in self.mods:
                continue
            if k == len(full) or depth > 20:
                return t
            name = full[k]
            if name in self.defines[t] and tuple(full[:k + 1]) not in self.mods:
                return t
            if name in self.reexports[t]:
                return self.target(self.reexports[t][name] + full[k + 1:], depth + 1)
            for g in self.globs[t]:
                if g in self.mods and (name in self.defines[g] or name in self.reexports[g] or self.globs[g]):
                    r = self.target(list(g) + full[k:], depth + 1)
                    if r != g or name in self.defines[g]:
                        return r
            return t
        return None

    def edges(self):
        edges = {m: set() for m in self.mods}
        for mod in self.mods:
            code, children = self.code[mod], self.children[mod]
            paths = []
            for m in re.finditer(r"\buse\s+([^;]+);", code):
                paths += expand(m.group(1))
            paths += re.findall(r"(?<![\w:])((?:crate|super|self)(?:::\w+)+)", code)
            paths += [p for p in re.findall(r"(?<![\w:])(\w+(?:::\w+)+)", code) if p.split("::")[0] in children]
            for p in paths:
                seg = [x for x in re.sub(r"\s+as\s+\w+$", "", p).split("::") if x]
                full = absolute(mod, seg, children)
                if full is None:
                    continue
                if full and full[-1] == "*":
                    full = full[:-1]
                t = self.target(full)
                if t is not None and t != mod:
                    edges[mod].add(t)
                    self.why.setdefault((mod, t), set()).add(p.strip())
        return edges


WHY = "--why" in sys.argv


def circles(edges):
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges[v]):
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

    sys.setrecursionlimit(10000)
    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def self_test():
    """The check can fail: a circle through `use super::` and `crate::` paths is found, a
    re-export and a test module's `use super::*` are not circles."""
    import tempfile

    cases = {
        "circle": ({"lib.rs": "mod a;\nmod b;\n", "a.rs": "use crate::b::B;\npub struct A;\n",
                    "b.rs": "pub struct B(crate::a::A);\n"}, 1),
        "child uses parent": ({"lib.rs": "mod m;\n", "m/mod.rs": "mod c;\npub use c::C;\npub struct P;\n",
                               "m/c.rs": "use super::P;\npub struct C(P);\n"}, 1),
        "re-export only": ({"lib.rs": "mod m;\npub use m::*;\n", "m/mod.rs": "mod c;\nmod t;\npub use c::*;\npub use t::T;\n",
                            "m/t.rs": "pub struct T;\n", "m/c.rs": "use super::T;\npub struct C(T);\n"}, 0),
        "test module": ({"lib.rs": "mod a;\npub use a::A;\n",
                         "a.rs": "pub struct A;\n#[cfg(test)]\n#[allow(dead_code)]\nmod tests {\n    use super::*;\n    use crate::A;\n}\n"}, 0),
    }
    for name, (files, want) in cases.items():
        with tempfile.TemporaryDirectory() as d:
            for f, text in files.items():
                os.makedirs(os.path.dirname(os.path.join(d, "src", f)), exist_ok=True)
                open(os.path.join(d, "src", f), "w").write(text)
            got = len(circles(Crate(modules_of(os.path.join(d, "src"))).edges()))
            if got != want:
                print(f"import_cycles.py self-test `{name}`: {got} circles, expected {want}")
                return False
    return True


def main():
    if not self_test():
        return 2
    args = [a for a in sys.argv[1:] if a != "--why"]
    root = args[0] if args else "."
    found, crates = 0, 0
    for dirpath, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if d not in ("target", ".git", "node_modules")]
        if "Cargo.toml" in files and os.path.isdir(os.path.join(dirpath, "src")):
            mods = modules_of(os.path.join(dirpath, "src"))
            if not mods:
                continue
            crates += 1
            crate = Crate(mods)
            edges = crate.edges()
            for comp in circles(edges):
                found += 1
                names = ["crate" + "".join("::" + s for s in m) for m in comp]
                print(f"{os.path.relpath(dirpath, root)}: a circle of imports: {', '.join(names)}")
                for m in comp:
                    inner = sorted("crate" + "".join("::" + s for s in t) for t in edges[m] if t in comp)
                    print(f"    {os.path.relpath(mods[m], root)} imports {', '.join(inner)}")
                    if WHY:
                        for t in sorted(edges[m]):
                            if t in comp:
                                print(f"        → {'::'.join(t) or 'crate'}: {', '.join(sorted(crate.why[(m, t)]))}")
    print(f"import circles: {found} in {crates} crates")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
