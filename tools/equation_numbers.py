"""Number the paper's equations from its LaTeX source and print ``label number`` lines.

Rules (IEEEtran's IEEEeqnarray): every row of an ``IEEEeqnarray`` is numbered unless it
carries ``\\IEEEnonumber``; ``IEEEeqnarray*`` rows are not numbered; ``\\IEEEyesnumber`` with
``\\IEEEyessubnumber`` starts sub-numbers (Na), (Nb), ..., and each later row with
``\\IEEEyessubnumber`` takes the next letter of the same N. Rows are split at ``\\\\`` outside
nested environments (bmatrix, array). The count runs in document order through the
appendix. A label on an unnumbered row names the display's next number (``eq:cle``
sits on the first, unnumbered row of a two-row display numbered (9)). A label placed
before ``\\IEEEyesnumber`` on the first row of a sub-numbered group (``eq:eom``, ``eq:u``,
``eq:cld``) names the whole group and gets the bare N.

Usage: python tools/equation_numbers.py /work/shared/paper/000_d584cf2d92902850.txt
"""

from __future__ import annotations

import re
import sys

BEGIN = re.compile(r"\\begin\{IEEEeqnarray(\*?)\}")
TOKEN = re.compile(r"\\begin\{[^}]*\}|\\end\{[^}]*\}|\\\\")
LABEL = re.compile(r"\\label\{([^}]*)\}")


def rows_of(body: str) -> list[str]:
    """Split an environment body into rows at top-level ``\\\\``."""
    rows, depth, start = [], 0, 0
    for m in TOKEN.finditer(body):
        tok = m.group(0)
        if tok.startswith("\\begin"):
            depth += 1
        elif tok.startswith("\\end"):
            depth -= 1
        elif depth == 0:
            rows.append(body[start : m.start()])
            start = m.end()
    rows.append(body[start:])
    return rows


def number(tex: str) -> list[tuple[str, str]]:
    out, n = [], 0
    pos = 0
    while (m := BEGIN.search(tex, pos)) is not None:
        starred = m.group(1) == "*"
        end = tex.index("\\end{IEEEeqnarray" + ("*" if starred else "") + "}", m.end())
        body = tex[m.end() : end]
        pos = end
        sub = None  # current sub-number letter index
        pending: list[str] = []  # labels met on unnumbered rows of this display
        for row in rows_of(body):
            labels = LABEL.findall(row)
            if starred or "\\IEEEnonumber" in row:
                tag = None
            elif "\\IEEEyesnumber" in row and "\\IEEEyessubnumber" in row:
                n += 1
                sub = 0
                tag = f"{n}a"
                # a label before \IEEEyesnumber names the group
                head = row[: row.index("\\IEEEyesnumber")]
                group = LABEL.findall(head)
                for g in group:
                    out.append((g, str(n)))
                labels = [x for x in labels if x not in group]
            elif "\\IEEEyessubnumber" in row and sub is not None:
                sub += 1
                tag = f"{n}{chr(ord('a') + sub)}"
            else:
                n += 1
                sub = None
                tag = str(n)
            if not row.strip():
                continue
            if tag is None:
                pending += labels  # wait for the display's number
                continue
            out += [(lab, tag) for lab in pending + labels]
            pending = []
        out += [(lab, "unnumbered") for lab in pending]
    return out


if __name__ == "__main__":
    tex = open(sys.argv[1]).read()
    seen = set()
    for lab, tag in number(tex):
        if lab not in seen:
            print(f"{lab:24s} ({tag})" if tag != "unnumbered" else f"{lab:24s} unnumbered")
            seen.add(lab)
