"""``python -m framework --cfg job`` with the units: the composed config as Hydra prints
it, each key followed by the comment its YAML file gives it (``k: 4.0  # z-score
threshold``, ``clearance: 0.0001  # m, ...``), so the parameter docs and units of
``conf/`` travel with the printed config. The comments come from ``config.yaml`` for the
top-level keys and from each config group's chosen option file (the package's ``conf/``
or the user's config folders) for its keys; a plugin without a YAML file has none."""
from __future__ import annotations

import re
from pathlib import Path

_KEY = re.compile(r"^(?P<indent> *)(?P<key>[^\s#:\-'\"][^:#]*?|'[^']*'|\"[^\"]*\"):(?P<rest>\s.*|)$")


def _comment_at(line: str) -> int | None:
    """Where the comment of a YAML line starts (a ``#`` after blank space, outside quotes)."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1] in " \t"):
            return i
    return None


def comments(text: str) -> dict[tuple[str, ...], str]:
    """key path -> comment of YAML ``text``: the comment on a key's line, continued by
    comment-only lines below it that start in the same column."""
    out: dict[tuple[str, ...], str] = {}
    stack: list[tuple[int, str]] = []
    last, column = None, None
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("#"):
            if last is not None and line.index("#") == column:
                out[last] += " " + stripped[1:].strip()
            continue
        m = _KEY.match(line)
        if not m:
            last = None
            continue
        indent = len(m["indent"])
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, m["key"].strip("'\"")))
        at = _comment_at(line)
        last, column = (tuple(k for _, k in stack), at) if at is not None else (None, None)
        if last is not None:
            out[last] = line[at + 1:].strip()
    return out


def annotate(yaml_text: str, notes: dict[tuple[str, ...], str]) -> str:
    """``yaml_text`` (block style, as ``OmegaConf.to_yaml`` writes it) with ``  # note``
    after each key whose path ``notes`` holds. A scalar that continues on the lines below
    (a long string wrapped) gets none, and its continuation lines are left alone."""
    lines = yaml_text.splitlines()
    out, stack = [], []
    scalar_at = None  # the indentation of a scalar key whose value may continue below
    for i, line in enumerate(lines):
        indent = len(line) - len(line.lstrip(" "))
        if scalar_at is not None and indent > scalar_at:
            out.append(line)
            continue
        scalar_at = None
        m = _KEY.match(line)
        if not m or _comment_at(line) is not None:
            out.append(line)
            continue
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, m["key"].strip("'\"")))
        note = notes.get(tuple(k for _, k in stack))
        if m["rest"].strip():
            scalar_at = indent
            following = lines[i + 1] if i + 1 < len(lines) else ""
            if following.strip() and len(following) - len(following.lstrip(" ")) > indent:
                note = None  # the value goes on below: a comment here would cut it
        out.append(f"{line}  # {note}" if note else line)
    return "\n".join(out) + "\n"


def config_notes(conf_dirs: list[Path], choices: dict[str, str | None]) -> dict[tuple[str, ...], str]:
    """The comments of the composed config's keys: ``config.yaml`` of the first folder
    of ``conf_dirs`` (the package's) for top-level keys, and ``<group>/<choice>.yaml``,
    the first found (the user's folders before the package's), for each group's keys."""
    notes: dict[tuple[str, ...], str] = {}
    main = Path(conf_dirs[0]) / "config.yaml"
    if main.is_file():
        notes.update(comments(main.read_text()))
    for group, choice in choices.items():
        if not choice or group.startswith("hydra") or "/" in group:
            continue
        for d in [*conf_dirs[1:], conf_dirs[0]]:
            f = Path(d) / group / f"{choice}.yaml"
            if f.is_file():
                text = f.read_text()
                if "@package _global_" in text:
                    break
                notes.update({(group, *path): c for path, c in comments(text).items()})
                break
    return notes
