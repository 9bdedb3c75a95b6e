"""Modelica front end: the rumoca compiler flattens a model to its structured flat IR.

The seam between the front end and the rest of the pipeline is rumoca's flat IR
(``Model.to_dict("flat")``), read by :mod:`ip3d.fmus.rumoca_ir`: it holds every equation,
``when`` clause, algorithm and source span, where the printed Base Modelica text leaves
events and algorithms out. rumoca runs in a subprocess (``python -m ip3d.fmus.frontend``) so
that a crash inside it (it can overflow its stack on very deep expressions) becomes an
error message instead of taking the build down.

Errors of the compiler reach the user as :class:`ModelicaError` naming the file and line.
rumoca gives a location for syntax errors but not for unresolved names or an unbalanced
model; for those this module finds the offending identifier, or the model's own
declaration, in the package sources.
"""
from __future__ import annotations

import atexit
import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["ModelicaError", "SourceLocation", "FlatSource", "flatten", "flat_key", "known_flat_key",
           "source_digest", "package_files", "class_file"]

# Seconds the front end may take for one class before the build gives up on it (a first
# class of MSL on a loaded machine can take minutes: IP3D_FRONTEND_TIMEOUT raises it).
FRONTEND_TIMEOUT = float(os.environ.get("IP3D_FRONTEND_TIMEOUT", "300"))
# Python recursion limit while reading and compiling a model (default 1000 allows only
# about 300 levels of nested expressions).
RECURSION_LIMIT = 20000


@dataclass(frozen=True)
class SourceLocation:
    """A place in a Modelica source file (1-based line and column)."""

    file: Path
    line: int
    column: int = 1

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


class ModelicaError(Exception):
    """A model could not be compiled; ``locations`` say where, ``message`` says what."""

    def __init__(self, message: str, locations: list[SourceLocation] | None = None):
        self.message = message
        self.locations = list(locations or [])
        where = "\n".join(f"  at {loc}" for loc in self.locations)
        super().__init__(message + ("\n" + where if where else ""))


@dataclass
class FlatSource:
    """What the front end gives the back end: rumoca's flat IR and where its spans point.

    ``ir`` is ``Model.to_dict("flat")``; ``files`` maps rumoca's source ids to files (and
    their text, to turn byte offsets into lines); ``text`` is rumoca's printed flat Modelica,
    kept as documentation only; ``key`` is a digest of the IR for the build cache;
    ``structural`` names the parameters rumoca evaluated into the model's structure
    (its DAE stage's ``is_tunable = false`` and ``evaluable``: array sizes, for ranges,
    branches).
    """

    model: str
    ir: dict
    files: dict[int, tuple[Path, str]] = field(default_factory=dict)
    text: str = ""
    key: str = ""
    structural: tuple[str, ...] = ()

    def location(self, span) -> SourceLocation | None:
        """The file, line and column of a rumoca span (``{"source", "start", "end"}``)."""
        if not isinstance(span, dict) or span.get("source") not in self.files:
            return None
        path, text = self.files[span["source"]]
        encoded = text.encode()
        start = max(0, min(int(span.get("start", 0)), len(encoded)))
        before = encoded[:start].decode(errors="replace")
        line = before.count("\n") + 1
        column = start - (encoded.rfind(b"\n", 0, start) + 1) + 1
        return SourceLocation(path, line, column)


def package_files(package_dir: Path) -> list[Path]:
    """All ``.mo`` files of a package directory tree, sorted."""
    return sorted(Path(package_dir).rglob("*.mo"))


def class_file(package_dir: Path, model: str) -> Path | None:
    """The file that defines the class ``model`` (a dotted name starting at the package).

    A class is found as a directory with a ``package.mo``, as a file ``Name.mo``, or
    declared inside the enclosing file; None when it is in none of them.
    """
    path = Path(package_dir)
    current = path / "package.mo"
    for part in model.split(".")[1:]:
        if (path / part).is_dir():
            path = path / part
            current = path / "package.mo"
        elif (path / f"{part}.mo").is_file():
            return path / f"{part}.mo"  # classes nested deeper live in this file
        else:
            return current if _declares(current, part) else None
    return current


def _declares(path: Path, name: str) -> bool:
    keyword = re.compile(r"\b(model|block|class|package|connector|record|type|function)\s+" + re.escape(name) + r"\b")
    return path.is_file() and any(keyword.search(line.split("//", 1)[0]) for line in path.read_text(errors="replace").splitlines())


_SPAN = re.compile(r"╭─\[(?P<file>[^\]]+?):(?P<line>\d+):(?P<col>\d+)\]")
_CODE_LINE = re.compile(r"^\s*[A-Z]+\d+\s*$")


def _syntax_errors(package_dir: Path) -> list[tuple[str, SourceLocation]]:
    import rumoca

    found = []
    for path in package_files(package_dir):
        for diag in rumoca.validate(str(path)):
            if diag.level != "error":
                continue
            match = _SPAN.search(diag.message)
            if match:
                loc = SourceLocation(Path(match["file"]), int(match["line"]), int(match["col"]))
            else:
                loc = SourceLocation(Path(diag.file or path), diag.line or 1, diag.column or 1)
            message = _headline(diag.message)
            previous = _previous_code_line(loc.file, loc.line)
            if previous and not previous[1].rstrip().endswith((";", "(", ",")):
                message += f" (line {previous[0]} does not end with ';')"
                found.append((message, SourceLocation(loc.file, previous[0], len(previous[1].rstrip()) + 1)))
            found.append((message, loc))
    return found


def _previous_code_line(path: Path, line: int):
    """The last line before ``line`` that holds code (not blank, not only a comment)."""
    try:
        lines = Path(path).read_text(errors="replace").splitlines()
    except OSError:
        return None
    for number in range(line - 1, 0, -1):
        code = lines[number - 1].split("//", 1)[0].strip()
        if code:
            return number, lines[number - 1].split("//", 1)[0]
    return None


def _headline(message: str) -> str:
    """The human sentence of a rumoca diagnostic (drops the code and the drawn excerpt)."""
    for line in message.splitlines():
        text = line.strip().lstrip("×").strip()
        if text and not _CODE_LINE.match(text):
            return text
    return message.strip()


def _find_identifier(package_dir: Path, name: str) -> list[SourceLocation]:
    """Where ``name`` occurs as a whole identifier outside comments and strings."""
    pattern = re.compile(r"(?<![\w.])" + re.escape(name) + r"(?![\w])")
    hits = []
    for path in package_files(package_dir):
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            code = re.sub(r'"[^"]*"', '""', line.split("//", 1)[0])
            match = pattern.search(code)
            if match:
                hits.append(SourceLocation(path, number, match.start() + 1))
    return hits


def _class_declaration(package_dir: Path, model: str) -> list[SourceLocation]:
    path = class_file(package_dir, model)
    if path is None or not path.is_file():
        return []
    short = model.rsplit(".", 1)[-1]
    keyword = re.compile(r"\b(model|block|class|package|connector|record)\s+" + re.escape(short) + r"\b")
    for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        if keyword.search(line):
            return [SourceLocation(path, number, 1)]
    return [SourceLocation(path, 1, 1)]


def source_digest(package_dir: Path | str, model: str, libraries=()) -> str:
    """A digest of everything a flatten of ``model`` reads.

    The contents of every ``.mo`` and ``package.order`` file of the package and of the
    libraries (by path relative to their root), the class's name, the library roots, the
    ``MODELICAPATH`` variable (rumoca may read it), rumoca's version and this module's
    source (which shapes the reply). Equal digests mean an equal flat IR: what the build's
    up-to-date check stands on (:func:`known_flat_key`).
    """
    import hashlib

    import rumoca

    digest = hashlib.sha256()
    for part in (model, rumoca.version(), os.environ.get("MODELICAPATH", ""), Path(__file__).read_text()):
        digest.update(part.encode() + b"\0")
    for root in [Path(package_dir)] + [Path(r) for r in libraries]:
        root = root.resolve()
        digest.update(str(root).encode() + b"\0")
        files = [root] if root.is_file() else sorted(
            p for p in root.rglob("*") if p.is_file() and (p.suffix == ".mo" or p.name == "package.order"))
        for path in files:
            digest.update(path.relative_to(root.parent if root.is_file() else root).as_posix().encode() + b"\0")
            digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def _memo_path(memo_dir: Path, model: str) -> Path:
    return Path(memo_dir) / f".{model}.flat-key"


def known_flat_key(package_dir: Path | str, model: str, libraries=(), memo_dir: Path | str | None = None,
                   digest: str | None = None) -> str | None:
    """The key of ``model``'s flat IR (:attr:`FlatSource.key`) as recorded in ``memo_dir``
    by an earlier :func:`flatten` of the same sources (:func:`source_digest`), else None.

    Without it, every up-to-date check of an FMU runs rumoca (about 0.2 s a class and 0.5 s
    to start it); with it, a check reads the package's files and hashes them.
    """
    if memo_dir is None:
        return None
    try:
        recorded = _memo_path(memo_dir, model).read_text().split()
    except OSError:
        return None
    digest = digest or source_digest(package_dir, model, libraries)
    return recorded[1] if len(recorded) == 2 and recorded[0] == digest else None


def flat_key(package_dir: Path | str, model: str, libraries=(), memo_dir: Path | str | None = None) -> str:
    """:attr:`FlatSource.key` of ``model``: recorded (:func:`known_flat_key`) or flattened."""
    digest = source_digest(package_dir, model, libraries) if memo_dir is not None else None
    key = known_flat_key(package_dir, model, libraries, memo_dir, digest)
    return key if key is not None else flatten(package_dir, model, libraries, memo_dir, digest).key


def _remember(memo_dir: Path, model: str, digest: str, key: str) -> None:
    path = _memo_path(memo_dir, model)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f"{path.name}.{os.getpid()}.partial")
    partial.write_text(f"{digest} {key}\n")
    partial.replace(path)


def flatten(package_dir: Path | str, model: str, libraries=(), memo_dir: Path | str | None = None,
            digest: str | None = None) -> FlatSource:
    """Compile ``model`` (e.g. ``"InvertedPendulum3D.Plant.Rig"``) to rumoca's flat IR.

    Parameters
    ----------
    package_dir : path
        Directory of the top-level package (holding its ``package.mo``).
    model : str
        Full dotted name of the class to flatten.
    libraries : iterable of path
        Library roots beside the package (:func:`ip3d.fmus.libraries.library_roots`).
    memo_dir : path, optional
        Where to record the flat IR's key for :func:`known_flat_key` (the FMU folder).
    digest : str, optional
        :func:`source_digest` of these sources, when the caller has it already.

    The front end runs in one worker process per build (per set of libraries), which keeps
    rumoca's parsed library between classes: MSL is parsed once, not once per class.

    Raises
    ------
    ModelicaError
        On any compiler error, with the file and line of its cause; also when rumoca
        crashes or takes longer than ``FRONTEND_TIMEOUT`` seconds.
    """
    package_dir = Path(package_dir).resolve()
    if memo_dir is not None and digest is None:
        digest = source_digest(package_dir, model, libraries)
    # deep expressions are deep JSON trees: the reader and the back end recurse through them
    sys.setrecursionlimit(max(sys.getrecursionlimit(), RECURSION_LIMIT))
    roots = [str(Path(r).resolve()) for r in libraries]
    try:
        reply = _worker_for(roots).ask({"package": str(package_dir), "model": model, "libraries": roots})
    except _WorkerTimeout:
        raise ModelicaError(f"the Modelica front end (rumoca) took more than {FRONTEND_TIMEOUT:.0f} s "
                            f"on {model}", _class_declaration(package_dir, model)) from None
    except _WorkerCrash as crash:
        if crash.signal:
            raise ModelicaError(
                f"the Modelica front end (rumoca) crashed (signal {crash.signal}) on {model}; "
                f"a likely cause is an expression nested too deeply for it: split it with "
                f"intermediate variables", _class_declaration(package_dir, model)) from None
        raise ModelicaError(f"the Modelica front end (rumoca) failed on {model}: {crash.detail}",
                            _class_declaration(package_dir, model)) from None
    if "error" in reply:
        error = reply["error"]
        raise ModelicaError(error["message"], [SourceLocation(Path(f), l, c) for f, l, c in error["locations"]])
    files = {int(source): (Path(path), text) for source, path, text in reply["files"]}
    # recorded only when no file changed while rumoca read them (the digest again, after it)
    if memo_dir is not None and source_digest(package_dir, model, libraries) == digest:
        _remember(Path(memo_dir), model, digest, reply["key"])
    return FlatSource(model, reply["ir"], files, reply["text"], reply["key"], tuple(reply.get("structural", ())))


class _WorkerTimeout(Exception):
    pass


class _WorkerCrash(Exception):
    def __init__(self, signal: int, detail: str = ""):
        self.signal, self.detail = signal, detail


class _Worker:
    """One ``python -m ip3d.fmus.frontend --serve`` process: a request (one JSON line) in, a reply out."""

    def __init__(self):
        self.process = subprocess.Popen([sys.executable, "-m", "ip3d.fmus.frontend", "--serve"],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        cwd=Path(__file__).resolve().parent.parent)

    def alive(self) -> bool:
        return self.process.poll() is None

    def ask(self, request: dict) -> dict:
        import selectors

        try:
            self.process.stdin.write((json.dumps(request) + "\n").encode())
            self.process.stdin.flush()
        except (BrokenPipeError, OSError):
            pass  # the reply read below finds the process gone
        chunks = []
        selector = selectors.DefaultSelector()
        selector.register(self.process.stdout, selectors.EVENT_READ)
        deadline = time_now() + FRONTEND_TIMEOUT
        try:
            while True:
                left = deadline - time_now()
                if left <= 0:
                    self.stop()
                    raise _WorkerTimeout()
                if not selector.select(timeout=min(left, 1.0)):
                    if not self.alive():
                        break
                    continue
                chunk = os.read(self.process.stdout.fileno(), 1 << 20)
                if not chunk:
                    break
                chunks.append(chunk)
                if chunk.endswith(b"\n"):
                    break
        finally:
            selector.close()
        data = b"".join(chunks)
        if not data.endswith(b"\n"):
            code = self.process.wait()
            detail = self.process.stderr.read().decode(errors="replace").strip().splitlines()[-1:] or ["no output"]
            raise _WorkerCrash(-code if code < 0 else 0, detail[0])
        try:
            return json.loads(data)
        except (ValueError, RecursionError):
            self.stop()
            raise _WorkerCrash(0, "its reply could not be read") from None

    def stop(self):
        if self.alive():
            self.process.kill()
        self.process.wait()


_WORKERS: dict[tuple, _Worker] = {}


def time_now() -> float:
    import time

    return time.monotonic()


def _worker_for(roots: list[str]) -> _Worker:
    """The live worker of this set of libraries (a new one after a crash)."""
    key = tuple(roots)
    worker = _WORKERS.get(key)
    if worker is None or not worker.alive():
        worker = _WORKERS[key] = _Worker()
    return worker


def stop_workers() -> None:
    """End the front end's worker processes (they also end with this process)."""
    while _WORKERS:
        _, worker = _WORKERS.popitem()
        worker.stop()


atexit.register(stop_workers)


# A package with more files than this is a library (MSL has 2509): its files are checked for
# syntax errors only when rumoca fails on it, not before every class.
PRECHECKED_FILES = 300

_SESSIONS: dict[tuple, object] = {}


def _session(package_dir: Path, roots: list[str]):
    """rumoca's session for this package and these libraries, kept between classes (it
    keeps the parsed libraries; it reads changed files again)."""
    import rumoca

    key = (str(package_dir), tuple(roots))
    if key not in _SESSIONS:
        while len(_SESSIONS) >= 2:
            _SESSIONS.pop(next(iter(_SESSIONS)))
        # rumoca's roots are folders that hold libraries (as MODELICAPATH's entries): given the
        # libraries themselves, a user's package does not resolve ModelicaServices.Machine.eps
        folders = list(dict.fromkeys(str(Path(r).parent) for r in roots))
        _SESSIONS[key] = rumoca.Session(roots=folders) if roots else rumoca.Session()
    return _SESSIONS[key]


def _flatten_here(package_dir: Path, model: str, roots=()) -> dict:
    """The worker's part of :func:`flatten` (runs rumoca in this process)."""
    import hashlib

    import rumoca

    top = package_dir / "package.mo"
    if not top.is_file():
        raise ModelicaError(f"no package.mo in {package_dir}")
    small = len(package_files(package_dir)) <= PRECHECKED_FILES
    if small:
        undecodable = _undecodable_files(package_dir)
        if undecodable:
            raise ModelicaError("Modelica files must be UTF-8: " + "; ".join(m for m, _ in undecodable),
                                [loc for _, loc in undecodable])
        _refuse_syntax_errors(package_dir)
    if class_file(package_dir, model) is None:
        raise ModelicaError(f"unknown class {model!r}: no such file in {package_dir}")
    try:
        compiled = _session(package_dir, list(roots)).load(str(top), model=model)
    except rumoca.CompileError as error:
        if not small:
            _refuse_syntax_errors(package_dir)
        raise _explain(str(error), package_dir, model) from None
    ir = compiled.to_dict("flat")
    try:
        dae = compiled.to_dict("dae")
    except Exception:  # rumoca's DAE export is used for its map of files and its tunability only
        dae = {}
    files = (dae.get("source_map") or {}).get("files") or []
    # parameters rumoca evaluated into the model's structure (sizes, for ranges, branches):
    # a value set at run time would not reach what they shaped. Not tunable and evaluable: a
    # final parameter bound to a tunable one (final k = V) is not tunable but not evaluable
    # either, and stays a calculated parameter
    structural = sorted(v["name"] for v in (dae.get("storage") or {}).get("variables") or []
                        if v.get("role") == "parameter" and (v.get("attributes") or {}).get("is_tunable") is False
                        and (v.get("attributes") or {}).get("evaluable") is True)
    used = _span_sources(ir)
    files = [entry for entry in files if int(entry[0]) in used]
    redeclared = _redeclare_modifiers([Path(path) for _, path, _ in files])
    if redeclared:
        raise ModelicaError(
            "rumoca 0.10 drops the modifier of a redeclared class (redeclare model D = C(p = v) keeps "
            "C's default of p; docs/fmus.md, upstream issues), so the FMU would be wrong: declare the "
            "modified class first (model C2 = C(p = v);) and redeclare that", redeclared)
    try:
        text = compiled.render("flat-modelica")
    except Exception:
        text = ""
    # the key leaves out source positions: a comment or a blank line is not a new model
    encoded = json.dumps(_without_positions(ir), sort_keys=True) + (json.dumps(structural) if structural else "")
    key = hashlib.sha256(encoded.encode()).hexdigest()
    return {"ir": ir, "files": files, "text": text, "key": key, "structural": structural}


def _refuse_syntax_errors(package_dir: Path) -> None:
    syntax = _syntax_errors(package_dir)
    if syntax:
        message = "Modelica syntax error: " + "; ".join(dict.fromkeys(m for m, _ in syntax))
        raise ModelicaError(message, [loc for _, loc in syntax])


def _span_sources(node) -> set[int]:
    """The source ids of every span in rumoca's IR (the files the model's classes are in)."""
    found = set()
    stack = [node]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            source = item.get("source")
            if isinstance(source, int) and "start" in item:
                found.add(source)
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
    return found


_REDECLARE_MODIFIER = re.compile(
    r"\bredeclare\s+(?:replaceable\s+)?(?:model|block|class|record|package|function|connector)\s+\w+\s*=\s*[\w.]+\s*\(")


def _redeclare_modifiers(paths) -> list[SourceLocation]:
    """Where a redeclaration in one of ``paths`` (the files of the classes a model uses)
    carries a class modifier (which rumoca 0.10 loses)."""
    found = []
    for path in paths:
        text = path.read_text(errors="replace")
        code = re.sub(r"//[^\n]*", "", text)
        for match in _REDECLARE_MODIFIER.finditer(code):
            found.append(SourceLocation(path, code[:match.start()].count("\n") + 1, 1))
    return found


_POSITION_KEYS = frozenset({"span", "source_span", "location", "token_number"})


def _without_positions(node):
    if isinstance(node, dict):
        return {k: _without_positions(v) for k, v in node.items() if k not in _POSITION_KEYS}
    if isinstance(node, list):
        return [_without_positions(v) for v in node]
    return node


def _undecodable_files(package_dir: Path) -> list[tuple[str, SourceLocation]]:
    found = []
    for path in package_files(package_dir):
        data = path.read_bytes()
        try:
            data.decode("utf-8")
        except UnicodeDecodeError as error:
            line = data[:error.start].count(b"\n") + 1
            found.append((f"{path.name} has a byte 0x{data[error.start]:02x} that is not UTF-8 (line {line})",
                          SourceLocation(path, line)))
    return found


_EXPERIMENT = re.compile(r"experiment\s*\(([^)]*)\)", re.S)
_EXPERIMENT_KEYS = {"StartTime": "start_time", "StopTime": "stop_time", "Tolerance": "tolerance",
                    "Interval": "step_size"}


def experiment_annotation(package_dir: Path, model: str) -> dict[str, float]:
    """The ``experiment(...)`` annotation of a class as Experiment keyword arguments."""
    path = class_file(Path(package_dir), model)
    if path is None or not path.is_file():
        return {}
    text = path.read_text(errors="replace")
    short = model.rsplit(".", 1)[-1]
    start = re.search(r"\b(model|block|class)\s+" + re.escape(short) + r"\b", text)
    end = re.search(r"\bend\s+" + re.escape(short) + r"\s*;", text)
    body = text[start.start() if start else 0:end.end() if end else len(text)]
    found = {}
    for match in _EXPERIMENT.finditer(body):
        for item in match.group(1).split(","):
            key, _, value = item.partition("=")
            key = key.strip()
            if key in _EXPERIMENT_KEYS:
                try:
                    found[_EXPERIMENT_KEYS[key]] = float(value.strip())
                except ValueError:
                    raise ModelicaError(f"experiment annotation of {model}: {key} = {value.strip()} is not a number",
                                        [SourceLocation(path, text[:match.start()].count("\n") + 1)]) from None
    return found


def class_location(package_dir: Path, model: str) -> SourceLocation | None:
    """Where the class ``model`` is declared (None when it is not found)."""
    found = _class_declaration(Path(package_dir), model)
    return found[0] if found else None


def _explain(text: str, package_dir: Path, model: str) -> ModelicaError:
    first = text.splitlines()[0] if text else "compile error"
    unresolved = re.findall(r"unresolved (type|function|component) reference: '([^']+)'", text)
    if unresolved:
        # An unknown class makes every use of its instance unresolved too: report the class.
        priority = {"type": 0, "function": 1, "component": 2}
        kind, name = min(unresolved, key=lambda found: priority[found[0]])
        what = {"type": "unknown class", "component": "unknown name", "function": "unknown function"}[kind]
        locations = _find_identifier(package_dir, name) or _class_declaration(package_dir, model)
        return ModelicaError(f"{what} {name!r} in {model}", locations)
    unbalanced = re.search(r"unbalanced model: (\d+) equations, (\d+) unknowns", text)
    if unbalanced:
        equations, unknowns = map(int, unbalanced.groups())
        return ModelicaError(
            f"unbalanced model {model}: {equations} equations for {unknowns} unknowns",
            _class_declaration(package_dir, model),
        )
    if re.search(r"clock (owner|identity)", text):
        several = _whens_with_several_samples(package_dir)
        if several:
            return ModelicaError(
                "several sample() in one when clause (a vector {sample(...), sample(...)}, sample(...) or "
                "sample(...), or sample() in an elsewhen) are refused by rumoca 0.10.2's DAE stage "
                "(\"" + first + "\"): write one when clause per sample(), each assigning its own "
                "variables, and combine those in equations", several)
    locations = [SourceLocation(Path(f), 1) for f in re.findall(r"^- (/\S+\.mo) ", text, re.M)]
    return ModelicaError(f"{model}: {first}", locations or _class_declaration(package_dir, model))


_WHEN_CLAUSE = re.compile(r"\bwhen\b(.*?)\bend\s+when\b", re.S)
_WHEN_CONDITION = re.compile(r"\b(?:else)?when\b(.*?)\bthen\b", re.S)


def _whens_with_several_samples(package_dir: Path) -> list[SourceLocation]:
    """Where a when clause's conditions (its elsewhen branches included) hold more than one
    sample() call, in the package's files."""
    found = []
    for path in package_files(package_dir):
        text = "\n".join(line.split("//", 1)[0] for line in path.read_text(errors="replace").splitlines())
        for clause in _WHEN_CLAUSE.finditer(text):
            conditions = _WHEN_CONDITION.findall(clause.group(0))
            if sum(len(re.findall(r"\bsample\s*\(", c)) for c in conditions) > 1:
                line = text.count("\n", 0, clause.start()) + 1
                column = clause.start() - (text.rfind("\n", 0, clause.start()) + 1) + 1
                found.append(SourceLocation(path, line, column))
    return found


def _answer(package_dir: Path, model: str, roots=()) -> dict:
    try:
        return _flatten_here(package_dir, model, roots)
    except ModelicaError as error:
        return {"error": {"message": error.message,
                          "locations": [[str(l.file), l.line, l.column] for l in error.locations]}}
    except RecursionError:
        return {"error": {"message": f"{model}: an expression is nested too deeply for the front end; "
                                     f"split it with intermediate variables", "locations": []}}


def _serve() -> int:
    """``python -m ip3d.fmus.frontend --serve``: one JSON request a line in, one reply a line out."""
    sys.setrecursionlimit(RECURSION_LIMIT)
    for line in sys.stdin:
        request = json.loads(line)
        reply = _answer(Path(request["package"]), request["model"], request.get("libraries", []))
        sys.stdout.write(json.dumps(reply) + "\n")
        sys.stdout.flush()
    return 0


def _worker(argv: list[str]) -> int:
    """``python -m ip3d.fmus.frontend PACKAGE_DIR CLASS [LIBRARY ...]``: the flat IR as JSON on stdout."""
    if argv[:1] == ["--serve"]:
        return _serve()
    sys.setrecursionlimit(RECURSION_LIMIT)
    package_dir, model = Path(argv[0]), argv[1]
    sys.stdout.write(json.dumps(_answer(package_dir, model, argv[2:])))
    return 0


if __name__ == "__main__":
    sys.exit(_worker(sys.argv[1:]))
