"""Count what crosses the package's module boundaries (an ast walk, nothing is imported).

Usage, from the root of a checkout::

    python tools/seams.py            # the three counts
    python tools/seams.py --list     # and every name, import and module counted

Counted over ``orientreg/`` (the ``datasets`` package aside):

1. names one module takes from another past its interface: an underscore
   name (a private module's underscore names included), or a plain name of a
   public module that is not in its ``__all__``; a private module's (file
   name starting with ``_``) plain names are its interface.  Taken by
   ``from orientreg.m import name``, by ``alias.name`` on an imported module,
   or by ``Name._attr`` on a class or function imported from another module.
   Given as distinct (taker, module, name) triples, as distinct (module,
   name) pairs and as uses;
2. imports of the package's own modules inside functions, outside ``cli.py``
   (whose deferral keeps ``--help`` fast);
3. the modules that define ``_repr_html_``.
"""

import argparse
import ast
import pathlib
import sys

PACKAGE = "orientreg"


def _modules(root):
    out = {}
    for path in sorted((root / PACKAGE).rglob("*.py")):
        rel = path.relative_to(root).with_suffix("")
        parts = list(rel.parts)
        if parts[1:2] == ["datasets"]:
            continue
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _all_names(tree):
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            try:
                return set(ast.literal_eval(node.value))
            except ValueError:
                return None
    return None


def _private(module):
    return module.rsplit(".", 1)[-1].startswith("_")


def _past_interface(module, name, interfaces):
    """Whether taking ``name`` from ``module`` passes its interface."""
    if name.startswith("__") and name.endswith("__"):
        return False
    if name.startswith("_"):
        return True
    if module not in interfaces or _private(module) or module == PACKAGE:
        return False
    public = interfaces[module]
    return public is not None and name not in public


def _resolve(node, here):
    """The absolute module of an ImportFrom."""
    if node.level == 0:
        return node.module
    base = here.split(".")[: -node.level] if not here.endswith("__init__") else here.split(".")
    return ".".join(base + ([node.module] if node.module else []))


def _imports(body_nodes, mod, aliases, imported, mods, interfaces, taken):
    """Bind the package imports among ``body_nodes`` (one scope's own statements)."""
    for node in body_nodes:
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith(PACKAGE + ".") or a.name == PACKAGE:
                    aliases[a.asname or a.name] = a.name
                else:
                    aliases.pop(a.asname or a.name, None)
        elif isinstance(node, ast.ImportFrom):
            src = _resolve(node, mod)
            for a in node.names:
                local = a.asname or a.name
                if not src or not src.startswith(PACKAGE):
                    aliases.pop(local, None)
                    imported.pop(local, None)
                    continue
                sub = f"{src}.{a.name}"
                if sub in mods:
                    aliases[local] = sub
                else:
                    imported[local] = (src, a.name)
                    if _past_interface(src, a.name, interfaces):
                        taken.append((mod, src, a.name, node.lineno))


def _own_nodes(scope):
    """The nodes of a scope, not those of the functions and classes nested in it."""
    stack = list(ast.iter_child_nodes(scope))
    while stack:
        node = stack.pop()
        yield node
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            stack.extend(ast.iter_child_nodes(node))


def _scope(scope, mod, aliases, imported, mods, interfaces, taken):
    """Names taken in one scope (module, class or function), then in its nested scopes."""
    aliases, imported = dict(aliases), dict(imported)
    own = list(_own_nodes(scope))
    _imports(own, mod, aliases, imported, mods, interfaces, taken)
    for node in own:
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            base = node.value.id
            if base in aliases and aliases[base] != mod:
                if _past_interface(aliases[base], node.attr, interfaces):
                    taken.append((mod, aliases[base], node.attr, node.lineno))
            elif base in imported and node.attr.startswith("_") and not (
                    node.attr.startswith("__") and node.attr.endswith("__")):
                src, name = imported[base]
                taken.append((mod, src, f"{name}.{node.attr}", node.lineno))
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            _scope(node, mod, aliases, imported, mods, interfaces, taken)


def count(root):
    mods = _modules(root)
    trees = {m: ast.parse(p.read_text(), str(p)) for m, p in mods.items()}
    interfaces = {m: _all_names(t) for m, t in trees.items()}
    taken, lazy, html = [], [], []
    for mod, tree in trees.items():
        _scope(tree, mod, {}, {}, mods, interfaces, taken)
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if fn.name == "_repr_html_":
                    html.append(mod)
                if mod == f"{PACKAGE}.cli":
                    continue
                for node in ast.walk(fn):
                    if isinstance(node, ast.ImportFrom):
                        src = _resolve(node, mod)
                        if src and src.startswith(PACKAGE):
                            lazy.append((mod, src, node.lineno))
                    elif isinstance(node, ast.Import):
                        for a in node.names:
                            if a.name.startswith(PACKAGE):
                                lazy.append((mod, a.name, node.lineno))
    return taken, sorted(set(lazy)), sorted(set(html))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", default=".", help="the checkout (default: the current folder)")
    p.add_argument("--list", action="store_true", help="list what is counted")
    args = p.parse_args(argv)
    taken, lazy, html = count(pathlib.Path(args.root))
    names = sorted({(a, b, c) for a, b, c, _ in taken})
    print(f"names taken past a module's interface: {len(names)} (taker, module, name), "
          f"{len({(b, c) for _, b, c in names})} distinct (module, name), {len(taken)} uses")
    print(f"imports of the package's modules inside functions (cli.py aside): {len(lazy)}")
    print(f"modules defining _repr_html_: {len(html)}")
    if args.list:
        for a, b, c in names:
            print(f"  taken  {a} <- {b}: {c}")
        for a, b, line in lazy:
            print(f"  lazy   {a}:{line} imports {b}")
        for m in html:
            print(f"  html   {m}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
