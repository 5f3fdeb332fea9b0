"""Sphinx configuration of the trackride_jax API reference (built from the docstrings).

Build: ``pip install -e ".[docs]"`` then ``sphinx-build -W --keep-going -b html docs/api docs/api/_build``;
``-W`` turns every warning (a broken cross-reference, a mis-indented docstring section) into an error.
"""

project = "trackride_jax"
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon"]
napoleon_google_docstring = True
napoleon_numpy_docstring = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"
default_role = "code"
exclude_patterns = ["_build"]
html_theme = "alabaster"
napoleon_use_ivar = True
# Cross-references are not checked strictly (nitpicky): many docstrings name helpers by their
# short name inside private modules, which the public page documents under ``trackride_jax``.
nitpicky = False
# types from other projects (no intersphinx: the build must work offline)
nitpick_ignore = [("py:class", "numpy.ndarray"), ("py:class", "jax.jaxlib._jax.Array"), ("py:class", "jax.Array"),
                  ("py:class", "collections.abc.Callable")]
