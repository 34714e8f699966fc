"""Every public function and class of :mod:`reference` names what it implements and documents its parameters.

Two checks per module of ``reference/`` (private ``_`` modules skipped):

* the docstring of every public function, class and public method (or
  property) defined in the module cites the paper: an equation, lemma,
  theorem, section, remark or figure;
* the numpydoc ``Parameters`` section of every public module-level function
  with parameters lists each of them (as python-control's docstring test
  does).  Methods are not held to this (interface methods such as
  ``step(obs)`` document their argument in the class docstring).

Exception classes (subclasses of ``BaseException``) must have a docstring but
are exempt from the citation check: they state an input convention, not an
equation.
"""

import importlib
import inspect
import pkgutil
import re

import pytest

import reference

CITATION = re.compile(r"Eq(s)?\.? ?\(|Lemma|Theorem|Section|Remark|Fig\.")

MODULES = sorted(
    name
    for _, name, _ in pkgutil.walk_packages(reference.__path__, prefix="reference.")
    if not any(part.startswith("_") for part in name.split(".")[1:])
)


def _public_members(module):
    """(qualified name, object, kind) for the public functions, classes and methods defined in ``module``."""
    out = []
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isfunction(obj):
            out.append((name, obj, "function"))
        elif inspect.isclass(obj):
            out.append((name, obj, "exception" if issubclass(obj, BaseException) else "class"))
            for mname, member in vars(obj).items():
                if mname.startswith("_"):
                    continue
                if isinstance(member, (staticmethod, classmethod)):
                    member = member.__func__
                if inspect.isfunction(member):
                    out.append((f"{name}.{mname}", member, "method"))
                elif isinstance(member, property) and member.fget is not None:
                    out.append((f"{name}.{mname}", member.fget, "property"))
    return out


def _documented_parameters(doc):
    """Names listed in the numpydoc ``Parameters`` section of ``doc`` (``a, b : type`` counts both)."""
    lines = inspect.cleandoc(doc).splitlines()
    names = set()
    for k, line in enumerate(lines):
        if line.strip() == "Parameters" and k + 1 < len(lines) and set(lines[k + 1].strip()) == {"-"}:
            body = lines[k + 2:]
            for m, entry in enumerate(body):
                if m + 1 < len(body) and body[m + 1].strip() and set(body[m + 1].strip()) == {"-"}:
                    break  # ``entry`` is the next section's title
                if entry and not entry.startswith(" "):
                    m = re.match(r"^\*{0,2}([\w, *]+?)\s*(:.*)?$", entry)
                    if m:
                        names.update(n.strip().lstrip("*") for n in m.group(1).split(","))
            break
    return names


def _signature_parameters(func, is_method):
    """Parameter names of ``func`` (without ``self`` / ``cls`` for a method)."""
    params = list(inspect.signature(func).parameters.values())
    if is_method and params and params[0].name in ("self", "cls"):
        params = params[1:]
    return [p.name for p in params]


@pytest.mark.parametrize("module_name", MODULES)
def test_public_docstrings_cite_the_paper(module_name):
    module = importlib.import_module(module_name)
    assert module.__doc__ and CITATION.search(module.__doc__), f"{module_name}: module docstring cites no equation"
    missing = []
    for qualname, obj, kind in _public_members(module):
        doc = inspect.getdoc(obj) if kind != "property" else obj.__doc__
        if not doc:
            missing.append(f"{qualname} ({kind}): no docstring")
        elif kind != "exception" and not CITATION.search(doc):
            missing.append(f"{qualname} ({kind}): docstring names no Eq./Lemma/Theorem/Section/Remark/Fig.")
    assert not missing, f"{module_name}:\n  " + "\n  ".join(missing)


@pytest.mark.parametrize("module_name", MODULES)
def test_public_functions_document_every_parameter(module_name):
    module = importlib.import_module(module_name)
    problems = []
    for qualname, obj, kind in _public_members(module):
        if kind != "function":
            continue
        params = _signature_parameters(obj, False)
        if not params:
            continue
        documented = _documented_parameters(inspect.getdoc(obj) or "")
        undocumented = [p for p in params if p not in documented]
        if undocumented:
            problems.append(f"{qualname}: parameters not in its numpydoc 'Parameters' section: {undocumented}")
    assert not problems, f"{module_name}:\n  " + "\n  ".join(problems)


def test_the_docstring_checker_itself_catches_offenders():
    def good(a, b, c):
        """Implements Eq. (8).

        Parameters
        ----------
        a, b : float
            Two.
        c : int
            One.

        Returns
        -------
        x : float
        """

    def bad(a, d):
        """Computes things.

        Parameters
        ----------
        a : float
        """

    assert _documented_parameters(inspect.getdoc(good)) == {"a", "b", "c"}
    assert _documented_parameters(inspect.getdoc(bad)) == {"a"}
    assert CITATION.search(inspect.getdoc(good)) and not CITATION.search(inspect.getdoc(bad))
    assert "reference.kinematics" in MODULES and "reference._checks" not in MODULES
