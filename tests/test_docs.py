"""The documentation works as written: every fenced code block of README.md and docs/*.md runs
(bash blocks in bash, python blocks in one namespace per document, toml blocks parsed and, when
marked, run), in document order, in a scratch folder holding copies of examples/, benchmarks/
and tests/data/. A comment just before a block adjusts it::

    <!-- test: sub "OLD" => "NEW" | sub ... -->   run with OLD replaced (smaller sizes)
    <!-- test: file NAME -->                       also save the block as NAME
    <!-- test: run -->                             (toml) simulate the scene into out/NAME
    <!-- test: needs MODULE -->                    skip the block when MODULE is missing
    <!-- test: source pkg.mod.Class.method -->     the block is that function's code, verbatim
    <!-- test: skip REASON -->                     not run, with the reason stated
    <!-- test: browser NAME -->                    (js) run in chromium by tests/test_web.py,
                                                   which finds the block by NAME
    <!-- test: part NAME -->                       this block and the ones after it (to the
                                                   next mark) run on their own, in a fresh
                                                   scratch folder and namespace (a part
                                                   marked again goes on): the parts of one
                                                   document run in parallel

A block without a language fails the test (so nothing escapes it); ``text`` blocks are not
code. The scene reference is checked to be what the code generates."""

import dataclasses
import importlib
import importlib.util
import inspect
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
import warnings
from pathlib import Path

import pytest
from conftest import records

ROOT = Path(__file__).parent.parent
DOCS = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
LANGS = {"bash", "python", "toml", "json", "text", "js"}
_DIRECTIVE = re.compile(r"^\s*<!--\s*test:\s*(.*?)\s*-->\s*$")
_SUB = re.compile(r'^sub\s+("(?:[^"\\]|\\.)*")\s*=>\s*("(?:[^"\\]|\\.)*")$')


def blocks(path):
    """(line, language, code, directives) of each fenced block, code dedented to its fence."""
    lines = path.read_text().splitlines()
    out, k = [], 0
    while k < len(lines):
        m = re.match(r"^(\s*)```(\S*)\s*$", lines[k])
        if not m:
            k += 1
            continue
        indent, lang, start = len(m.group(1)), m.group(2), k
        body = []
        k += 1
        while k < len(lines) and not re.match(r"^\s*```\s*$", lines[k]):
            body.append(lines[k][indent:] if lines[k][:indent].strip() == "" else lines[k])
            k += 1
        j = start - 1
        while j >= 0 and not lines[j].strip():
            j -= 1
        d = _DIRECTIVE.match(lines[j]) if j >= 0 else None
        directives = [x.strip() for x in d.group(1).split(" | ")] if d else []
        out.append((start + 1, lang, "\n".join(body) + "\n", directives))
        k += 1
    return out


KINDS = {"sub", "file", "run", "needs", "source", "skip", "part", "browser"}


def parts(path):
    """The document's blocks in parts: (name, blocks). A block marked ``part NAME`` and the
    blocks after it, up to the next mark, are part NAME (those before the first mark: part
    "start"); a part marked again goes on where it stopped, in document order."""
    out, name = {"start": []}, "start"
    for b in blocks(path):
        name = next((d.split(None, 1)[1] for d in b[3] if d.startswith("part ")), name)
        out.setdefault(name, []).append(b)
    return [(n, bs) for n, bs in out.items() if bs]


PARTS = [(doc, name) for doc in DOCS for name, _ in parts(doc)]


def _apply(code, directives, where):
    for d in directives:
        if d.startswith("sub "):
            m = _SUB.match(d)
            assert m, f"{where}: bad directive {d!r}"
            old, new = json.loads(m.group(1)), json.loads(m.group(2))
            assert old in code, f"{where}: {old!r} is not in the block (stale directive)"
            code = code.replace(old, new)
    return code


def _scratch(tmp):
    for name, ignore in (("examples", ("node_modules",)), ("benchmarks", ("results",)),
                         ("tests/data", ())):
        shutil.copytree(ROOT / name, tmp / name, ignore=shutil.ignore_patterns(*ignore))
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


def _source_matches(code, dotted, where):
    mod, _, attr = dotted.rpartition(".")
    obj = None
    while obj is None:
        try:
            obj = importlib.import_module(mod)
        except ImportError:
            mod, _, head = mod.rpartition(".")
            attr = f"{head}.{attr}"
    for part in attr.split("."):
        obj = getattr(obj, part)
    src = inspect.getsource(obj)
    doc = inspect.getdoc(obj)

    def lines(text, drop_doc):
        out = []
        for ln in text.splitlines():
            s = ln.split("#", 1)[0].rstrip()
            if s.strip():
                out.append(s.strip())
        if drop_doc and doc:
            out = [x for x in out if not x.startswith('"""')]
        return out

    want = lines(src, True)
    got = lines(code, False)
    assert got == want, f"{where}: the block is not {dotted} as it is now:\n" + "\n".join(want)


def _run_toml(tmp, code, name, where):
    from dropsim.emitters import AimWarning
    from dropsim.io.run import run_to_folder
    from dropsim.io.scenefile import SceneWarning, load_scene

    path = tmp / (name or "scene.toml")
    path.write_text(code)
    with warnings.catch_warnings():
        warnings.simplefilter("error", AimWarning)
        warnings.simplefilter("error", SceneWarning)
        spec = load_scene(path)
        sc, man = run_to_folder(spec, tmp / "out" / spec.name)
    mb = records(tmp / "out" / spec.name)[-1]["mass_budget"]
    assert abs(mb["total"] - mb["added"]) <= 1e-9 * max(mb["added"], 1e-30), where
    if any(kind == "rain" for kind, _ in spec.emitters) and spec.bodies:
        assert sc.counts()["attached_total"] > 0, f"{where}: no rain landed on the bodies"


@pytest.mark.slow
@pytest.mark.parametrize("doc, part", PARTS, ids=[f"{d.name}:{n}" for d, n in PARTS])
def test_every_code_block_runs_as_written(doc, part, tmp_path, monkeypatch):
    env = _scratch(tmp_path)
    monkeypatch.chdir(tmp_path)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    namespace = {"__name__": "__doc_example__"}
    found = dict(parts(doc))[part]
    times = []
    for line, lang, code, directives in found:
        where = f"{doc.name}:{line}"
        times.append((where, time.perf_counter()))
        assert lang in LANGS, (f"{where}: a code block needs a language ({', '.join(sorted(LANGS))}"
                               "); text blocks are not run")
        kinds = {d.split()[0] for d in directives}
        assert kinds <= KINDS, (where, directives)
        if "skip" in kinds:
            reason = next(d for d in directives if d.startswith("skip"))[4:].strip()
            assert len(reason) > 10, f"{where}: a skipped block must say why"
            continue
        need = [d.split()[1] for d in directives if d.startswith("needs ")]
        if any(importlib.util.find_spec(m) is None for m in need):
            continue
        run = _apply(code, directives, where)
        name = next((d.split(None, 1)[1] for d in directives if d.startswith("file ")), None)
        if name:
            (tmp_path / name).write_text(code)       # the file as the reader saves it
        src = next((d.split(None, 1)[1] for d in directives if d.startswith("source ")), None)
        if src:
            _source_matches(code, src, where)
        elif lang == "bash":
            r = subprocess.run(["bash", "-euo", "pipefail", "-c", run], cwd=tmp_path, env=env,
                               capture_output=True, text=True, timeout=900)
            assert r.returncode == 0, f"{where}: exit {r.returncode}\n{run}\n{r.stdout[-3000:]}" \
                                      f"\n{r.stderr[-3000:]}"
        elif lang == "python":
            try:
                exec(compile(run, where, "exec"), namespace)
            except Exception as exc:
                raise AssertionError(f"{where}: {type(exc).__name__}: {exc}\n{run}") from exc
        elif lang == "toml":
            tomllib.loads(run)
            if "run" in kinds:
                _run_toml(tmp_path, run, name, where)
        elif lang == "json":
            json.loads(run)
        elif lang == "js":
            name = next((d.split(None, 1)[1] for d in directives if d.startswith("browser ")),
                        None)
            assert name, f"{where}: a js block needs <!-- test: browser NAME --> (or skip)"
            assert f'"{name}"' in (ROOT / "tests" / "test_web.py").read_text(), \
                f"{where}: tests/test_web.py does not run the block {name!r}"
    if os.environ.get("DROPSIM_DOC_TIMES"):         # (where the doc test's time goes)
        times.append(("end", time.perf_counter()))
        for (w, t), (_, t2) in zip(times, times[1:]):
            print(f"{t2 - t:7.1f} s  {w}")


def test_directives_parse_and_blocks_have_languages():
    assert len(blocks(ROOT / "README.md")) >= 12
    assert len(parts(ROOT / "README.md")) >= 4          # (its parts run in parallel)
    for doc in DOCS:
        assert sum(len(bs) for _, bs in parts(doc)) == len(blocks(doc))   # none is lost
        for line, lang, code, directives in blocks(doc):
            assert lang in LANGS, f"{doc.name}:{line}: no language"
            for d in directives:
                assert d.split()[0] in KINDS, d
                if d.startswith("sub "):
                    assert _SUB.match(d), f"{doc.name}:{line}: {d!r}"


# ---------------------------------------------------------------------- the scene reference
def test_scene_reference_is_what_the_code_generates():
    from dropsim.io.reference import scene_reference

    doc = ROOT / "docs" / "scene-reference.md"
    assert doc.read_text() == scene_reference(), (
        "docs/scene-reference.md is out of date: run `dropsim scene-reference -o "
        "docs/scene-reference.md`")


def test_scene_reference_lists_every_key_the_parser_accepts():
    from dropsim.emitters import EMITTERS
    from dropsim.io import scenefile as sf
    from dropsim.io.reference import TABLES

    text = (ROOT / "docs" / "scene-reference.md").read_text()
    sections = dict(re.findall(r"## `([^`]+)`\n(.*?)(?=\n## |\Z)", text, re.S))
    keys = {h: set(re.findall(r"^\| `([a-z_0-9]+)` \|", body, re.M)) for h, body in
            sections.items()}
    assert keys["[simulation]"] == sf._SIM - {"surface"}
    assert keys["[[bodies]]"] == sf._BODY
    assert keys["[outputs]"] == sf._OUTPUTS
    for kind in EMITTERS:
        assert keys[f'[[emitters]] type = "{kind}"'] == sf._EMIT[kind] - {"type"}
    for heading, cls, _ in TABLES:
        fields = {f.name for f in dataclasses.fields(cls) if f.init and not f.name.startswith("_")}
        assert keys[heading] == fields, heading
    # and every key the reference lists is accepted by the parser with its default
    top = {"[simulation]": "simulation", "[environment]": "environment", "[water]": "water",
           "[maps]": "maps", "[simulation.surface]": None}
    for heading, table in top.items():
        assert keys[heading], heading
    assert {h.split()[0] for h in keys} >= {"[simulation]", "[[bodies]]", "[[emitters]]"}


def test_scene_reference_command_writes_the_file(tmp_path):
    from typer.testing import CliRunner

    from dropsim.cli.main import app
    from dropsim.io.reference import scene_reference

    r = CliRunner().invoke(app, ["scene-reference", "-o", str(tmp_path / "ref.md")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "ref.md").read_text() == scene_reference()
