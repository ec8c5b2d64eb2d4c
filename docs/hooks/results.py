"""MkDocs hook: the results page, built at build time from the committed result files.

Sources (read, never written):

* ``experiments/README.md``: its index table, the one whose header has the columns
  ``question | script | results | figure | machine`` (any order, extra columns kept);
* ``experiments/results/**/*.md``: the committed Markdown tables, embedded;
* ``experiments/results/**/*.json``: key numbers (machine, summary, scalars, the rows);
* ``experiments/figures/*``: copied into the built site under ``figures/`` (mkdocs copies them
  as generated files; nothing is written into the repository).

A file the index lists but the repository lacks is shown as "missing", never an error. The
page is ``docs/results.md``: its marker ``<!-- results:generated -->`` is replaced.

The hook also

* turns a reference to a missing figure (``figures/NAME``) on any page into a "missing" note,
  so a figure removed from experiments/figures does not break the build;
* fills ``<!-- api:exports -->`` on the API index page with a table of the names
  ``jaxdp/__init__.py`` re-exports, each linked to its documentation (read with ``ast``);
* gives a public module of jaxdp that has no ``docs/api/<name>.md`` a generated API page,
  added to the nav's API section;
* says so on the changelog page when ``CHANGELOG.md`` is absent;
* silences the docstring warnings listed in `KNOWN_DOCSTRING_WARNINGS` (problems to fix in
  jaxdp/, each named there), and nothing else;
* keeps unit brackets in docstrings literal: ``[tf, tf + 6 s] [deg]`` is Markdown for a
  reference link to "deg", which mkdocstrings would hand to autorefs as a cross-reference;
  such references to a unit (`UNITS`) are put back as the text they were.
"""

from __future__ import annotations

import ast
import glob
import html
import json
import logging
import math
import os
import re

from mkdocs.structure.files import File

RESULTS_PAGE = "results.md"
MARKER = "<!-- results:generated -->"
EXPORTS_PAGE = "api/index.md"
EXPORTS_MARKER = "<!-- api:exports -->"
CHANGELOG_PAGE = "changelog.md"  # includes CHANGELOG.md (pymdownx.snippets)
INDEX_COLUMNS = ("question", "script", "results", "figure", "machine")
FIGURES_URI = "figures"
DATA_URI = "data"  # the committed result files (not .md), downloadable from the site
UNITS = {"deg", "rad", "m", "s", "kg", "ms", "hz", "deg/s", "rad/s", "m/s", "n m s/rad"}
MAX_ROWS = 60
MAX_COLUMNS = 14

_state: dict = {}

#: Docstring problems griffe warns about, to be fixed at the source (file, message part).
#: `mkdocs build --strict` fails on any other.
KNOWN_DOCSTRING_WARNINGS: tuple = (
    # (file, part of griffe's message): none today; add one only with the fix it waits for
)


class _KnownDocstringWarnings(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        msg = record.getMessage()
        return not any(f in msg and part in msg for f, part in KNOWN_DOCSTRING_WARNINGS)


for _name in ("mkdocs.plugins.griffe", "griffe"):
    logging.getLogger(_name).addFilter(_KnownDocstringWarnings())


# --------------------------------------------------------------------------------------------
# Paths


def _root(config) -> str:
    return os.path.dirname(os.path.abspath(config["config_file_path"]))


def _rel(path: str, root: str) -> str:
    return os.path.relpath(path, root).replace(os.sep, "/")


def _expand_braces(text: str) -> list[str]:
    m = re.search(r"\{([^{}]*)\}", text)
    if not m:
        return [text]
    out = []
    for alt in m.group(1).split(","):
        out += _expand_braces(text[: m.start()] + alt.strip() + text[m.end():])
    return out


_PATHLIKE = re.compile(r"^[\w./*{},+-]+\.[\w{},*]+$|^[\w./*{},+-]+/$")


def _cell_paths(cell: str) -> list[str]:
    """The file paths a table cell names: link targets, `code` spans that look like paths,
    bare words with an extension; braces expanded."""
    found = [t for _, t in re.findall(r"\[([^\]]*)\]\(([^)\s]+)\)", cell)]
    rest = re.sub(r"\[([^\]]*)\]\(([^)\s]+)\)", " ", cell)
    found += [c for c in re.findall(r"`([^`]+)`", rest) if _PATHLIKE.match(c.strip())]
    rest = re.sub(r"`[^`]*`", " ", rest)
    found += [w for w in re.findall(r"[\w./{},*+-]+", rest) if _PATHLIKE.match(w) and "/" in w
              or re.match(r"^[\w.-]+\.(json|md|csv|txt|png|py|sh|npz)$", w)]
    out = []
    for f in found:
        f = f.strip().strip(",;")
        if f.startswith(("http://", "https://", "#")):
            continue
        for g in _expand_braces(f):
            if g not in out:
                out.append(g)
    return out


def _resolve(path: str, root: str, base: str) -> list[str]:
    """Existing files for `path` (relative to `base`, then to the repository root; globs);
    [] when there is none."""
    path = path.split("#")[0]
    for start in (base, root, os.path.join(root, "experiments")):
        full = os.path.normpath(os.path.join(start, path))
        if any(ch in path for ch in "*?["):
            hits = sorted(p for p in glob.glob(full) if os.path.isfile(p))
            if hits:
                return hits
        elif os.path.isfile(full):
            return [full]
    return []


def _shown_path(path: str, root: str, base: str) -> str:
    """`path` as the repository path a reader would look for."""
    for start in (base, root):
        full = os.path.normpath(os.path.join(start, path))
        if full.startswith(root) and os.path.exists(os.path.dirname(full)):
            return _rel(full, root)
    return path


# --------------------------------------------------------------------------------------------
# Markdown helpers


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v).lower() if v is not None else "null"
    if isinstance(v, int):
        return f"{v}"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.6g}"
    if isinstance(v, str):
        return v.replace("|", "\\|").replace("\n", " ")
    if isinstance(v, list):
        if len(v) <= 8 and all(isinstance(x, (int, float, str, bool)) or x is None for x in v):
            return "[" + ", ".join(_fmt(x) for x in v) + "]"
        return f"({len(v)} values)"
    if isinstance(v, dict):
        if len(v) <= 6 and all(not isinstance(x, (dict, list)) for x in v.values()):
            return "{" + ", ".join(f"{k}: {_fmt(x)}" for k, x in v.items()) + "}"
        return f"({len(v)} entries)"
    return html.escape(str(v))


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _indent(lines: list[str], n: int = 4) -> list[str]:
    return [(" " * n + line) if line else "" for line in lines]


def _neutralize_links(text: str, root: str, base: str) -> str:
    """Links in embedded Markdown: figures point to the copied figure, other repository
    files become code spans (the site does not hold them), URLs stay."""

    def fix(m):
        bang, label, target = m.group(1), m.group(2), m.group(3)
        if target.startswith(("http://", "https://", "mailto:")):
            return m.group(0)
        if target.startswith("#"):  # a section of the source file, not of this page
            return label
        hits = _resolve(target, root, base)
        if hits and os.path.dirname(hits[0]) == _state.get("figures_dir"):
            return f"{bang}[{label}]({FIGURES_URI}/{os.path.basename(hits[0])})"
        shown = _rel(hits[0], root) if hits else _shown_path(target, root, base)
        return f"{label} (`{shown}`)" if label and label != shown else f"`{shown}`"

    return re.sub(r"(!?)\[([^\]]*)\]\(([^)\s]+)\)", fix, text)


def _demote_headings(text: str, top: int) -> str:
    """Headings of an embedded file moved below level `top`."""
    lines, fence = [], False
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fence = not fence
        m = re.match(r"^(#{1,6})\s+(.*)$", line)
        if m and not fence:
            line = "#" * min(6, top + len(m.group(1))) + " " + m.group(2)
        lines.append(line)
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# JSON key numbers


def _machine(d: dict) -> str | None:
    m = d.get("machine")
    parts = []
    if isinstance(m, dict):
        for k in ("gpu", "cpu", "cpu_count", "processor", "backend", "platform", "device",
                  "python", "jax", "numpy", "mujoco", "mujoco_mjx", "diffilqrax"):
            if m.get(k) not in (None, "", []):
                parts.append(f"{k}: {_fmt(m[k])}")
    else:
        for k in ("device", "cpu_count", "jax"):
            if d.get(k) not in (None, ""):
                parts.append(f"{k}: {_fmt(d[k])}")
    return ", ".join(parts) or None


def _rows_table(rows: list) -> list[str]:
    rows = [r for r in rows if isinstance(r, dict)]
    if not rows:
        return []
    cols: list[str] = []
    for r in rows:
        for k, v in r.items():
            if k not in cols and not isinstance(v, dict) and not (
                    isinstance(v, list) and len(v) > 8):
                cols.append(k)
    cols = cols[:MAX_COLUMNS]
    body = [[_fmt(r.get(c, "")) if c in r else "" for c in cols] for r in rows[:MAX_ROWS]]
    out = _table(cols, body)
    if len(rows) > MAX_ROWS:
        out.append("")
        out.append(f"({len(rows) - MAX_ROWS} more rows in the file)")
    return out


def _json_summary(path: str, root: str) -> list[str]:
    try:
        with open(path, encoding="utf-8") as f:
            d = json.load(f)
    except (OSError, ValueError) as e:
        return [f"*could not be read: {html.escape(str(e))}*"]
    out = []
    if not isinstance(d, dict):
        return [f"{type(d).__name__} of {len(d) if hasattr(d, '__len__') else 1} values"]
    machine = _machine(d)
    if machine:
        out.append(f"- **machine**: {machine}")
    summary = d.get("summary")
    if isinstance(summary, dict):
        for k, v in summary.items():
            if isinstance(v, dict):
                inner = ", ".join(f"{a}: {_fmt(b)}" for a, b in v.items()
                                  if not isinstance(b, (dict, list)) or len(b) <= 8)
                out.append(f"- **{k}**: {inner}")
            else:
                out.append(f"- **{k}**: {_fmt(v)}")
    skip = {"machine", "summary", "rows", "cases", "device", "cpu_count", "jax"}
    for k, v in d.items():
        if k in skip:
            continue
        if isinstance(v, (int, float, str, bool)) or v is None:
            out.append(f"- **{k}**: {_fmt(v)}")
        elif isinstance(v, list) and len(v) <= 8 and all(
                not isinstance(x, (dict, list)) for x in v):
            out.append(f"- **{k}**: {_fmt(v)}")
        elif isinstance(v, dict) and k in ("settings", "args", "config", "agreement") and v:
            inner = ", ".join(f"{a}: {_fmt(b)}" for a, b in v.items()
                              if not isinstance(b, (dict, list)))
            if inner:
                out.append(f"- **{k}**: {inner}")
    for key in ("rows", "lq", "plan", "iterated", "curves"):
        rows = d.get(key)
        if isinstance(rows, list) and rows and isinstance(rows[0], dict):
            table = _rows_table(rows)
            if table:
                out += ["", f'??? info "{key} ({len(rows)})"', ""] + _indent(table) + [""]
    return out or ["(no scalar values)"]


# --------------------------------------------------------------------------------------------
# The index table of experiments/README.md


def _split_row(line: str) -> list[str]:
    line = line.strip()
    if line.startswith("|"):
        line = line[1:]
    if line.endswith("|"):
        line = line[:-1]
    cells, cur, code = [], "", False
    i = 0
    while i < len(line):
        ch = line[i]
        if ch == "`":
            code = not code
        if ch == "\\" and i + 1 < len(line) and line[i + 1] == "|":
            cur += "|"
            i += 2
            continue
        if ch == "|" and not code:
            cells.append(cur.strip())
            cur = ""
        else:
            cur += ch
        i += 1
    cells.append(cur.strip())
    return cells


def _index_table(text: str):
    """(header, rows) of the first table whose header holds INDEX_COLUMNS, or None."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if not line.strip().startswith("|"):
            continue
        header = [re.sub(r"[*_`]", "", c).strip().lower() for c in _split_row(line)]
        if all(col in header for col in INDEX_COLUMNS):
            rows = []
            for row in lines[i + 2:]:
                if not row.strip().startswith("|"):
                    break
                cells = _split_row(row)
                cells += [""] * (len(header) - len(cells))
                rows.append(dict(zip(header, cells)))
            return header, rows
    return None


# --------------------------------------------------------------------------------------------
# The page


def _file_block(path: str, root: str, level: int) -> list[str]:
    """What the page shows for one existing result file."""
    rel = _rel(path, root)
    out = []
    if path.endswith(".md"):
        with open(path, encoding="utf-8") as f:
            text = f.read()
        text = _neutralize_links(text, root, os.path.dirname(path))
        out += [f"`{rel}`:", "", _demote_headings(text, level), ""]
    elif path.endswith(".json"):
        out += [f"`{rel}` ([download]({DATA_URI}/{_rel(path, _state['results_dir'])})):", ""]
        out += _json_summary(path, root) + [""]
    elif os.path.dirname(path) == _state.get("figures_dir"):
        name = os.path.basename(path)
        out += [f"![{name}]({FIGURES_URI}/{name})", "", f"`{rel}`", ""]
    elif path.startswith(_state.get("results_dir", "\0") + os.sep):
        out += [f"`{rel}` ([download]({DATA_URI}/{_rel(path, _state['results_dir'])}))", ""]
    else:
        out += [f"`{rel}`", ""]
    return out


def _cell_links(cell: str, root: str, base: str, anchor: str) -> str:
    """An index cell with each file marked: present (code) or missing."""
    paths = _cell_paths(cell)
    if not paths:
        return _neutralize_links(cell, root, base) or " "
    parts = []
    for p in paths:
        hits = _resolve(p, root, base)
        shown = _rel(hits[0], root) if len(hits) == 1 else _shown_path(p, root, base)
        parts.append(f"[`{shown}`](#{anchor})" if hits else f"`{shown}` **missing**")
    return "<br>".join(parts)


def build_results(root: str) -> str:
    exp = os.path.join(root, "experiments")
    readme = os.path.join(exp, "README.md")
    results_dir = _state["results_dir"]
    shown: set[str] = set()
    out: list[str] = []

    index = None
    if os.path.isfile(readme):
        with open(readme, encoding="utf-8") as f:
            index = _index_table(f.read())
    if index is None:
        why = ("has no index table (columns question, script, results, figure, machine)"
               if os.path.isfile(readme) else "is missing")
        out += ["!!! warning \"Index\"", f"    `experiments/README.md` {why}; the committed "
                "result files are listed below without it.", ""]
    else:
        header, rows = index
        extra = [c for c in header if c not in INDEX_COLUMNS and c]
        cols = list(INDEX_COLUMNS) + extra
        table_rows, sections = [], []
        for n, row in enumerate(rows, 1):
            anchor = f"result-{n}"
            question = _neutralize_links(row.get("question", ""), root, exp) or f"row {n}"
            cells = [f"[{question}](#{anchor})"]
            for c in cols[1:]:
                if c in ("script", "results", "figure"):
                    cells.append(_cell_links(row.get(c, ""), root, exp, anchor))
                else:
                    cells.append(_neutralize_links(row.get(c, ""), root, exp) or " ")
            table_rows.append(cells)
            sec = [f"### {re.sub(r'[`*]', '', question)} {{#{anchor}}}", ""]
            for c in ("script", "machine") + tuple(extra):
                v = row.get(c, "").strip()
                if c == "script" and _cell_paths(v):
                    v = ", ".join(
                        f"`{_rel(_resolve(p, root, exp)[0], root)}`" if _resolve(p, root, exp)
                        else f"`{_shown_path(p, root, exp)}` **missing**"
                        for p in _cell_paths(v))
                elif v:
                    v = _neutralize_links(v, root, exp)
                if v:
                    sec.append(f"- **{c}**: {v}")
            sec.append("")
            for c in ("figure", "results"):
                for p in _cell_paths(row.get(c, "")):
                    hits = _resolve(p, root, exp)
                    if not hits:
                        sec += [f"`{_shown_path(p, root, exp)}`: **missing**", ""]
                        continue
                    for h in hits:
                        sec += _file_block(h, root, 3)
                        shown.add(h)
            sections += sec
        out += ["## Index", "", "From the index table of `experiments/README.md`; each question "
                "links to its files below.", ""]
        out += _table([c.capitalize() for c in cols], table_rows) + [""]
        out += ["## Results by question", ""] + sections

    rest = []
    if os.path.isdir(results_dir):
        for path in sorted(glob.glob(os.path.join(results_dir, "**", "*.md"), recursive=True)):
            if path not in shown:
                rest += [f"### {_rel(path, root)}", ""] + _file_block(path, root, 3)[2:]
        jsons = [p for p in sorted(glob.glob(os.path.join(results_dir, "**", "*.json"),
                                             recursive=True)) if p not in shown]
    else:
        jsons = []
        out += ["`experiments/results/` is missing.", ""]
    if rest:
        out += ["## Other committed result tables", ""] + rest
    if jsons:
        out += ["## Other result files: key numbers", "",
                "Numbers shown to 6 significant digits; the files hold them in full.", ""]
        for path in jsons:
            out += [f"### {_rel(path, results_dir)}", ""] + _file_block(path, root, 3)
    figs = _state.get("figures", [])
    unshown = [f for f in figs if f not in shown]
    if unshown:
        out += ["## Other figures", ""]
        for f in unshown:
            out += _file_block(f, root, 3)
    return "\n".join(out)


# --------------------------------------------------------------------------------------------
# API exports


def _defines(root: str, module: str, name: str) -> bool:
    """Whether jaxdp.`module` defines `name` as a function or a class."""
    base = os.path.join(root, "jaxdp", *module.split("."))
    path = base + ".py" if os.path.isfile(base + ".py") else os.path.join(base, "__init__.py")
    try:
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read())
    except (OSError, SyntaxError):
        return False
    return any(isinstance(n, (ast.FunctionDef, ast.ClassDef)) and n.name == name
               for n in tree.body)


def build_exports(root: str) -> str:
    init = os.path.join(root, "jaxdp", "__init__.py")
    try:
        with open(init, encoding="utf-8") as f:
            tree = ast.parse(f.read())
    except (OSError, SyntaxError) as e:
        return f"*jaxdp/__init__.py could not be read: {e}*"
    rows = []
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
            for a in node.names:
                name = a.asname or a.name
                if name.startswith("_"):
                    continue
                module = f"jaxdp.{node.module}"
                target = f"{module}.{a.name}"
                # Functions and classes have their own entry; constants are shown on their
                # module's (mkdocstrings renders no entry for an undocumented assignment).
                link = target if _defines(root, node.module, a.name) else module
                rows.append([f"`jaxdp.{name}`", f"[`{target}`][{link}]"])
    if not rows:
        return ""
    return "\n".join(_table(["name", "defined in"], rows))


# --------------------------------------------------------------------------------------------
# Hooks


def _api_modules(root: str) -> list[str]:
    """jaxdp's public top-level modules and subpackages (the API reference has a page each)."""
    pkg = os.path.join(root, "jaxdp")
    names = []
    for entry in sorted(os.listdir(pkg)) if os.path.isdir(pkg) else []:
        path = os.path.join(pkg, entry)
        if entry.endswith(".py") and not entry.startswith("_"):
            names.append(entry[:-3])
        elif os.path.isfile(os.path.join(path, "__init__.py")) and not entry.startswith("_"):
            names.append(entry)
    return names


def on_config(config):
    """A module of jaxdp that the API reference has no page for gets a generated one (its
    module docstring and members), listed at the end of the API section of the nav."""
    root = _root(config)
    docs = config["docs_dir"]
    listed = set(re.findall(r"api/([\w.]+)\.md", json.dumps(config["nav"] or [])))
    extra = [n for n in _api_modules(root)
             if n not in listed and not os.path.isfile(os.path.join(docs, "api", n + ".md"))]
    _state["extra_api"] = extra
    for item in config["nav"] or []:
        if isinstance(item, dict) and "API reference" in item:
            item["API reference"] = list(item["API reference"]) + [
                {f"jaxdp.{n}": f"api/{n}.md"} for n in extra]
    return config


def on_files(files, config):
    root = _root(config)
    for name in _state.get("extra_api", []):
        files.append(File.generated(config, f"api/{name}.md",
                                    content=f"# `jaxdp.{name}`\n\n::: jaxdp.{name}\n"))
    _state["root"] = root
    _state["figures_dir"] = os.path.join(root, "experiments", "figures")
    _state["results_dir"] = os.path.join(root, "experiments", "results")
    figs = sorted(glob.glob(os.path.join(_state["figures_dir"], "*")))
    figs = [f for f in figs
            if os.path.isfile(f) and f.lower().endswith((".png", ".svg", ".jpg", ".gif"))]
    _state["figures"] = figs
    for f in figs:
        files.append(File.generated(config, f"{FIGURES_URI}/{os.path.basename(f)}",
                                    abs_src_path=f))
    if os.path.isdir(_state["results_dir"]):
        for f in sorted(glob.glob(os.path.join(_state["results_dir"], "**", "*"),
                                  recursive=True)):
            if os.path.isfile(f) and not f.endswith(".md"):
                files.append(File.generated(
                    config, f"{DATA_URI}/{_rel(f, _state['results_dir'])}", abs_src_path=f))
    return files


def on_page_markdown(markdown, page, config, files):
    root = _state.get("root") or _root(config)
    src = page.file.src_uri
    if src == RESULTS_PAGE and MARKER in markdown:
        markdown = markdown.replace(MARKER, build_results(root))
    if src == EXPORTS_PAGE and EXPORTS_MARKER in markdown:
        markdown = markdown.replace(EXPORTS_MARKER, build_exports(root))
    if src == CHANGELOG_PAGE and not os.path.isfile(os.path.join(root, "CHANGELOG.md")):
        note = "# Changelog\n\n*`CHANGELOG.md` is not in this checkout.*"
        markdown = re.sub(r'^--8<--\s*"CHANGELOG.md"\s*$', note, markdown, flags=re.M)
    # A figure reference whose file is gone: a note instead of a broken link.
    depth = src.count("/")
    prefix = "../" * depth + FIGURES_URI + "/"
    names = {os.path.basename(f) for f in _state.get("figures", [])}

    def figure(m):
        name = m.group(3)
        if name in names:
            return m.group(0)
        return f"*(figure missing: `experiments/figures/{name}`)*"

    markdown = re.sub(r"(!?)\[([^\]]*)\]\(" + re.escape(prefix) + r"([^)\s]+)\)", figure,
                      markdown)
    return markdown


_AUTOREF = re.compile(r"<autoref\b([^>]*)\bidentifier=\"([^\"]+)\"([^>]*)>(.*?)</autoref>", re.S)


def on_page_content(html_text, page, config, files):
    """Reference links to a unit ("[tf, tf + 6 s] [deg]" in a docstring) back to text."""

    def unit(m):
        ident = m.group(2)
        if ident.lower() in UNITS:
            return f"[{m.group(4)}] [{ident}]"
        return m.group(0)

    return _AUTOREF.sub(unit, html_text)
