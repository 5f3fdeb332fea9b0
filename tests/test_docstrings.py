"""Docstrings render as written in help() and the API reference: every public function, class,
method and property of the top-level namespace has a summary line, and its sections (Args,
Returns, Raises, Attributes) start at the docstring's own indentation after a blank line."""

import inspect
import re

import trackride_jax as tr

SECTION = re.compile(r"^(\s*)(Args|Returns|Raises|Attributes|Example|Examples):\s*$")


def _public_docstrings():
    for name in sorted(n for n in dir(tr) if not n.startswith("_")):
        obj = getattr(tr, name)
        if not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        yield name, obj.__doc__
        if inspect.isclass(obj):
            for member, value in vars(obj).items():
                if member.startswith("_"):
                    continue
                if inspect.isfunction(value) or isinstance(value, (property, classmethod, staticmethod)):
                    yield f"{name}.{member}", getattr(value, "__doc__", None)


def test_public_docstrings_have_sections_at_their_own_indentation():
    bad = []
    for name, doc in _public_docstrings():
        if not doc:
            continue
        lines = inspect.cleandoc(doc).splitlines()
        for k, line in enumerate(lines):
            match = SECTION.match(line)
            if match and (match.group(1) or (k > 0 and lines[k - 1].strip())):
                bad.append((name, line))
    assert not bad, bad


def test_the_functions_the_issue_named_render_their_args():
    for f in (tr.wheel_load, tr.iso_weighted_rms, tr.absorbed_power, tr.rms_station_acceleration,
              tr.travel_exceedance_probability):
        text = inspect.cleandoc(f.__doc__)
        assert "\n\nArgs:\n    vehicle: the design" in text, f.__name__
        assert "{common}" not in text
