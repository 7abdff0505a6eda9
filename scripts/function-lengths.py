#!/usr/bin/env python3
"""Lists the functions of C++ sources longer than a limit (lines from the first line of the
signature to the closing brace, both included), longest first; exits 1 if there is any.

    scripts/function-lengths.py [--limit 120] [FOLDER_OR_FILE ...]   (default: src)

A function is a brace block whose header (the text since the previous ';', '{' or '}') has a
parameter list and which lies directly in a namespace, a class or at file scope; lambdas and
blocks inside functions count towards the function that holds them. Comments, string and
character literals are blanked first, so braces inside them do not count.
"""
import argparse
import os
import re
import sys

CONTROL = re.compile(r"^\s*(if|for|while|switch|catch|do|else|try)\b")
SCOPE = re.compile(r"\b(namespace|class|struct|union|enum)\b[^()]*$")


def blank(text):
    """Replaces comments and literals by spaces, keeping line breaks."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif text.startswith('R"', i):
            m = re.match(r'R"([^(]*)\(', text[i:])
            end = text.find(")" + m.group(1) + '"', i) if m else -1
            j = n if end < 0 else end + len(m.group(1)) + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif c in "\"'":
            j = i + 1
            while j < n and text[j] != c:
                j += 2 if text[j] == "\\" else 1
            out.append(" " * (j + 1 - i))
            i = j + 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def functions(path):
    text = blank(open(path, encoding="utf-8", errors="replace").read())
    text = re.sub(r"^\s*#.*$", "", text, flags=re.M)  # preprocessor lines
    stack = []  # (kind, start line, header)
    header, line, header_line = "", 1, 1
    for c in text:
        if c == "\n":
            line += 1
        if not header.strip():
            header_line = line
        if c == "{":
            inside_function = any(kind == "function" for kind, _, _ in stack)
            h = " ".join(header.split())
            if inside_function:
                kind = "block"
            elif SCOPE.search(h) and "(" not in h:
                kind = "scope"
            elif "(" in h and not CONTROL.match(h) and "=" not in h.split("(")[0]:
                kind = "function"
            elif h.startswith("extern"):
                kind = "scope"
            else:
                kind = "block"
            stack.append((kind, header_line, h))
            header = ""
        elif c == "}":
            if stack:
                kind, start, h = stack.pop()
                if kind == "function":
                    name = re.findall(r"([~\w:<>]+)\s*\(", h)
                    yield (line - start + 1, name[0] if name else h[:40], start)
            header = ""
        elif c == ";":
            header = ""
        else:
            header += c


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--limit", type=int, default=120)
    parser.add_argument("paths", nargs="*", default=["src"])
    args = parser.parse_args()
    files = []
    for p in args.paths:
        if os.path.isdir(p):
            for folder, _, names in os.walk(p):
                files += [os.path.join(folder, f) for f in names if f.endswith((".cpp", ".h"))]
        else:
            files.append(p)
    long = []
    for f in sorted(files):
        for length, name, start in functions(f):
            if length > args.limit:
                long.append((length, f"{f}:{start}", name))
    for length, where, name in sorted(long, reverse=True):
        print(f"{length:5d}  {where}  {name}")
    return 1 if long else 0


if __name__ == "__main__":
    sys.exit(main())
