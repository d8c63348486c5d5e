"""The prose a user reads speaks of the project, not of how its work was organised.

README, docs, the YAML comments and the benchmark scripts state findings by setting and date;
they never point at issue numbers, at "the issue", or at the sessions the work was done in, and
links stay inside the repository (a clone has nothing outside it).
"""

import glob
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: the texts a user reads
FILES = sorted(
    {"README.md"}
    | {os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, "docs", "**", "*.md"), recursive=True)}
    | {os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, "hyperparams", "*.yml"))}
    | {os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, "benchmarks", "*.py"))}
)

WORK_ORDER = [
    (re.compile(r"\bissues?[\s#-]*\d+", re.I), "an issue number"),
    (re.compile(r"\b(the|this|that)\s+issue('s)?\b", re.I), "'the issue'"),
    (re.compile(r"\bsessions?\b", re.I), "a session"),
    (re.compile(r"\b(a|the|another)\s+helper('s)?\b|\bcoordinator", re.I), "who did the work"),
]
#: a markdown link or image whose target leaves the repository
OUTSIDE = re.compile(r"\]\((\.\./[^)]*)\)|`(\.\./shared/[^`]*)`")


def _lines(path):
    with open(os.path.join(ROOT, path), encoding="utf-8") as handle:
        return handle.read().splitlines()


def test_the_files_are_there():
    assert {"README.md", os.path.join("docs", "rules.md"), os.path.join("docs", "plateau.md"),
            os.path.join("hyperparams", "rppo.yml")} <= set(FILES)


@pytest.mark.parametrize("path", sorted(FILES))
def test_no_issue_or_session_wording(path):
    found = [f"{path}:{number}: {why}: {line.strip()[:100]}"
             for number, line in enumerate(_lines(path), 1)
             for pattern, why in WORK_ORDER if pattern.search(line)]
    assert not found, "\n".join(found)


@pytest.mark.parametrize("path", [f for f in FILES if f.endswith(".md")])
def test_links_stay_in_the_repository(path):
    found = []
    for number, line in enumerate(_lines(path), 1):
        for match in OUTSIDE.finditer(line):
            found.append(f"{path}:{number}: {match.group(1) or match.group(2)}")
        for target in re.findall(r"\]\(([^)#:\s]+)(?:#[^)]*)?\)", line):  # relative links resolve
            if not os.path.exists(os.path.join(ROOT, os.path.dirname(path), target)):
                found.append(f"{path}:{number}: broken link {target}")
    assert not found, "\n".join(found)


def test_the_patterns_catch_what_they_are_for():
    caught = ["as in issue 6", "(issue-12, item 4)", "issue #11", "the issue's 45-minute limit",
              "runs of the fifth session", "a helper's test run"]
    fine = ["item 0 on a random column", "the issues a newcomer hits are fixed", "tissue 4", "study helpers"]
    assert all(any(p.search(text) for p, _ in WORK_ORDER) for text in caught)
    assert not any(p.search(text) for p, _ in WORK_ORDER for text in fine)
