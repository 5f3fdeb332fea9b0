"""Report text (Markdown, sentences) built from result objects: no jax, no files."""
