"""The README's Python example runs as written and prints the values its comments give, its
first lines give the two commands, it stays short and for users, and its relative links point
to files that exist."""

import pathlib
import re

ROOT = pathlib.Path(__file__).parent.parent
README = ROOT / "README.md"

MAX_BYTES = 12_500

# Words of a lab notebook, not of a user's README: internal issue and item numbers, which
# machines were or were not available, GPU time running out.
FORBIDDEN = [
    r"\bissues? \d",
    r"\bitems? \d",
    r"GPU time",
    r"\bwere lent\b",
    r"\bwas lent\b",
    r"\bin progress\b",
    r"\bsession\b",
    r"\b20\d\d-\d\d-\d\d\b",  # dates of work
]


def numbers(line: str) -> list[float]:
    return [float(v) for v in re.findall(r"(?<![\w.])[-+]?\d+\.?\d*(?:e[-+]?\d+)?", line)]


def test_readme_python_example_runs_and_prints_what_it_says(capsys):
    text = README.read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    exec(compile(block, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    out = {line.split(":")[0]: line.split(":", 1)[1] for line in printed.splitlines()
           if ":" in line}
    # maneuver C, N = 350, the 1 ms check: "about 1e-5" deg, "about 1e-6" of the quintic, as
    # the comments say; the ratio inside the headline table's range for A, B, C (0.7e-6 to
    # 2.1e-6 of the quintic, th5 and th6, to the digit shown)
    sway = numbers(out["residual sway [deg]"])
    ratio = numbers(out["ratio to the quintic"])
    assert len(sway) == len(ratio) == 2, out
    assert all(3e-6 < v < 3e-5 for v in sway), sway
    assert all(0.65e-6 <= v < 2.15e-6 for v in ratio), ratio
    assert re.search(r"tf = 3.2 s planned in \d+\.\d{3} s", printed), printed


def test_readme_starts_with_setup_and_test_commands():
    lines = README.read_text().splitlines()
    first = [l for l in lines[:6] if l.startswith("python3 -m venv")]
    assert len(first) == 2
    assert "jaxdp plan" in first[0]
    assert "pytest" in first[1]


def test_readme_is_short_and_has_no_history_words():
    data = README.read_bytes()
    assert len(data) <= MAX_BYTES, f"README.md is {len(data)} bytes, at most {MAX_BYTES}"
    text = data.decode("utf-8")
    found = [(p, m.group(0)) for p in FORBIDDEN for m in re.finditer(p, text, re.I)]
    assert not found, f"README.md has history words: {found}"


def test_readme_relative_links_exist():
    text = README.read_text()
    text = re.sub(r"```.*?```", "", text, flags=re.S)  # code blocks hold no links
    targets = re.findall(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)", text)
    targets += re.findall(r"^\[[^\]]+\]:\s*(\S+)", text, re.M)  # reference definitions
    relative = [t for t in targets if not re.match(r"^[a-z][a-z0-9+.-]*:|^#|^//", t, re.I)]
    assert relative, "README.md has no relative links (it should link the docs)"
    missing = [t for t in relative if not (ROOT / t.split("#")[0]).exists()]
    assert not missing, f"README.md links to files that do not exist: {missing}"
