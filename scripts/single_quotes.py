"""Rewrite double-quoted strings as single-quoted ones where no escape is needed.

The one quote style of the repository (flake8-quotes, tests/test_lint.py): a string in
double quotes whose text holds no single quote and no escaped double quote gets single
quotes, and a triple-double-quoted string that is not a docstring gets triple single
quotes. Docstrings keep their double quotes. A file is rewritten only if its syntax tree
stays the same (checked).

Usage: python scripts/single_quotes.py FILE.py ...
"""

import ast
import io
import sys
import tokenize

DOUBLE, SINGLE = '"', "'"


def docstring_rows(tree) -> set:
    """Return the first lines of the module's, classes' and functions' docstrings."""
    rows = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef,
                             ast.AsyncFunctionDef)):
            body = node.body
            if (body and isinstance(body[0], ast.Expr)
                    and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                rows.add(body[0].lineno)
    return rows


def convert(src: str) -> str:
    """Return ``src`` with its strings in single quotes where no escape is needed."""
    tree = ast.parse(src)
    docs = docstring_rows(tree)
    lines = src.splitlines(keepends=True)
    edits = []   # (row, first column, end column, new text), each within one line
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type != tokenize.STRING:
            continue
        i = 0
        while tok.string[i] not in (DOUBLE, SINGLE):
            i += 1
        rest = tok.string[i:]
        (r0, c0), (r1, c1) = tok.start, tok.end
        if rest.startswith(DOUBLE * 3):
            body = rest[3:-3]
            if r0 in docs or SINGLE * 3 in body or body.endswith((SINGLE, '\\')):
                continue
            edits.append((r0, c0 + i, c0 + i + 3, SINGLE * 3))
            edits.append((r1, c1 - 3, c1, SINGLE * 3))
        elif rest.startswith(DOUBLE):
            body = rest[1:-1]
            if SINGLE in body or '\\' + DOUBLE in body:
                continue
            edits.append((r0, c0 + i, c1, SINGLE + body + SINGLE))
    for row, a, b, text in sorted(edits, reverse=True):
        line = lines[row - 1]
        lines[row - 1] = line[:a] + text + line[b:]
    out = ''.join(lines)
    if ast.dump(ast.parse(out)) != ast.dump(tree):
        raise ValueError('the syntax tree would change')
    return out


def main(paths) -> int:
    """Convert each file of ``paths`` in place when its strings change; exit status."""
    for path in paths:
        with open(path) as f:
            src = f.read()
        out = convert(src)
        if out != src:
            with open(path, 'w') as f:
                f.write(out)
            print(f'converted {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
