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
nitpicky = True  # every cross-reference must resolve
# types from other projects (no intersphinx: the build must work offline)
nitpick_ignore = [("py:class", "numpy.ndarray"), ("py:class", "jax.jaxlib._jax.Array"), ("py:class", "jax.Array"),
                  ("py:class", "collections.abc.Callable"),
                  # field types of PaperStudy, containers not exported by name
                  ("py:class", "trackride_jax.analysis._paper_study.MonteCarloComparison"),
                  ("py:class", "trackride_jax.analysis._paper_study.ClaimsCheck")]
nitpick_ignore_regex = [("py:class", r"jax(lib)?\..*Array"), ("py:class", r"numpy\..*")]  # robust to versions
